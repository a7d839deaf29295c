"""Shared part of the I2C IMU drivers (ICM-20948, MPU-9250) on smbus2.

* The bus object is injectable: anything with the smbus2 calls used here
  (``read_byte_data``, ``write_byte_data``, ``read_i2c_block_data``, ``close``);
  on the robot it is ``smbus2.SMBus(cfg.imu_hardware.i2c_bus)``, in tests the
  register emulator in ``emulate_imu``.
* Every I2C transaction is retried ``cfg.imu_hardware.retries`` times on
  ``OSError``; then ``hal.ImuError`` is raised naming the bus, address,
  register and the last error. Nothing is swallowed: ``stats`` counts retries.
* Samples are scaled to SI (m/s^2, rad/s, uT), rotated from the chip frame into
  the body frame with ``cfg.imu.chip_to_body`` (rows = body axes in chip
  coordinates, so ``v_body = C @ v_chip``), then the calibration (if any) is
  applied: ``v = R_level @ v_body`` for accel, gyro and mag, and the gyro bias
  (body frame, measured through the same pipeline) is subtracted.
* The magnetometer is read through the chip's I2C bypass with its data-ready /
  overflow handshake, at most at its 100 Hz rate; ``ImuSample.mag`` is None on
  ticks without a fresh, valid magnetometer sample (or if the magnetometer was
  not found: ``mag_error`` says why). A magnetometer I2C failure costs only
  that tick's ``mag`` (counted in ``stats["mag_errors"]``), never the
  accel/gyro sample.
* Timestamps come from an injectable clock (default ``time.monotonic``), taken
  right after the accel/gyro burst read.
* Frozen data: a live 16-bit sensor never returns the same 12 accel/gyro bytes
  many times in a row (noise). After ``stale_reads`` identical raw samples
  (default: 0.25 s worth at ``imu.rate_hz``, at least 20) -- e.g. the chip
  reset itself on a brown-out and sleeps, or the bus returns a stuck value --
  ``read`` raises ``ImuError`` and the next ``read`` re-initialises the chip
  (probe + configure). A frozen "level" IMU on a roof must never look healthy.
"""
import math
import time
from typing import Any, Callable, Dict, List, Optional, Tuple

import numpy as np

from hexapod.hal.errors import ImuError
from hexapod.hal.interfaces import Imu
from hexapod.hal.types import ImuSample

from .calibration import ImuCalibration

GRAVITY = 9.80665
ACCEL_LSB_PER_G = {2: 16384.0, 4: 8192.0, 8: 4096.0, 16: 2048.0}
ACCEL_FS_BITS = {2: 0, 4: 1, 8: 2, 16: 3}
GYRO_LSB_PER_DPS = {250: 131.0, 500: 65.5, 1000: 32.8, 2000: 16.4}
GYRO_FS_BITS = {250: 0, 500: 1, 1000: 2, 2000: 3}
MAG_UT_PER_LSB = 0.15
MAG_ADDRESS = 0x0C


def s16(hi: int, lo: int) -> int:
    v = (hi << 8) | lo
    return v - 0x10000 if v >= 0x8000 else v


def nearest_setting(table: Dict[int, float], want_hz: float) -> int:
    """The filter setting whose bandwidth is nearest to ``want_hz`` (on a log scale)."""
    return min(table, key=lambda k: (abs(math.log(table[k] / want_hz)), k))


def open_smbus(bus_number: int) -> Any:
    try:
        import smbus2
    except ImportError as exc:   # pragma: no cover - smbus2 is a runtime dependency
        raise ImuError("smbus2 is not installed: %s" % exc) from None
    try:
        return smbus2.SMBus(bus_number)
    except (OSError, IOError) as exc:
        raise ImuError("cannot open I2C bus /dev/i2c-%d: %s (is i2c enabled, is the user in "
                       "the i2c group?)" % (bus_number, exc)) from None


class I2cImu(Imu):
    """Base class; subclasses implement ``_probe``, ``_configure``, ``_read_raw``."""

    CHIP = "imu"

    def __init__(self, cfg, bus: Any = None, clock: Callable[[], float] = time.monotonic,
                 sleep: Callable[[float], None] = time.sleep,
                 calibration: Optional[ImuCalibration] = None, use_mag: bool = True,
                 stale_reads: Optional[int] = None):
        hw, ic = cfg.imu_hardware, cfg.imu
        self.bus_number = int(hw.i2c_bus)
        self.address = int(hw.address)
        self.retries = int(hw.retries)
        self.dlpf_hz = float(hw.dlpf_hz)
        self.rate_hz = float(ic.rate_hz)
        if int(ic.accel_range_g) not in ACCEL_LSB_PER_G:
            raise ImuError("imu.accel_range_g must be one of %s, got %r"
                           % (sorted(ACCEL_LSB_PER_G), ic.accel_range_g))
        if int(ic.gyro_range_dps) not in GYRO_LSB_PER_DPS:
            raise ImuError("imu.gyro_range_dps must be one of %s, got %r"
                           % (sorted(GYRO_LSB_PER_DPS), ic.gyro_range_dps))
        self.accel_range_g = int(ic.accel_range_g)
        self.gyro_range_dps = int(ic.gyro_range_dps)
        self.accel_scale = GRAVITY / ACCEL_LSB_PER_G[self.accel_range_g]
        self.gyro_scale = math.radians(1.0) / GYRO_LSB_PER_DPS[self.gyro_range_dps]
        self.chip_to_body = np.array(ic.chip_to_body, dtype=float)
        self._clock, self._sleep = clock, sleep
        self.use_mag = use_mag
        self.mag_ok = False
        self.mag_error: Optional[str] = None
        self.mag_every = max(1, int(round(self.rate_hz / 100.0)))
        self._tick = 0
        self.stale_reads = (max(20, int(0.25 * self.rate_hz)) if stale_reads is None
                            else int(stale_reads))
        self._last_raw: Optional[Tuple[int, ...]] = None
        self._t_fresh = 0.0
        self._same = 0
        self._needs_init = False
        self.stats = {"reads": 0, "retries": 0, "failures": 0, "mag_samples": 0,
                      "mag_overflows": 0, "mag_errors": 0, "stale": 0, "reinits": 0}
        self._mag_fail = 0
        self.notes: List[str] = []
        self.set_calibration(calibration)
        self._own_bus = bus is None
        self.bus = open_smbus(self.bus_number) if bus is None else bus
        try:
            self._probe()
            self._configure()
        except Exception:
            self.close()
            raise

    # ----------------------------------------------------------------- calibration
    def set_calibration(self, calibration: Optional[ImuCalibration]) -> None:
        self.calibration = calibration
        if calibration is None or calibration.is_identity:
            self._m = self.chip_to_body
            self._bias = np.zeros(3)
        else:
            self._m = np.array(calibration.level_matrix()) @ self.chip_to_body
            self._bias = np.array(calibration.gyro_bias, dtype=float)

    # ----------------------------------------------------------------- i2c with retries
    @property
    def where(self) -> str:
        return "%s on /dev/i2c-%d address 0x%02X" % (self.CHIP, self.bus_number, self.address)

    def _io(self, what: str, fn: Callable[..., Any], *args: Any) -> Any:
        last: Optional[BaseException] = None
        for attempt in range(self.retries + 1):
            try:
                return fn(*args)
            except OSError as exc:
                last = exc
                if attempt < self.retries:
                    self.stats["retries"] += 1
        self.stats["failures"] += 1
        raise ImuError("%s: I2C %s failed after %d attempt%s: %s"
                       % (self.where, what, self.retries + 1, "" if self.retries == 0 else "s",
                          last)) from None

    def _rb(self, reg: int, addr: Optional[int] = None) -> int:
        a = self.address if addr is None else addr
        return int(self._io("read of register 0x%02X at 0x%02X" % (reg, a),
                            self.bus.read_byte_data, a, reg))

    def _wb(self, reg: int, value: int, addr: Optional[int] = None) -> None:
        a = self.address if addr is None else addr
        self._io("write of 0x%02X to register 0x%02X at 0x%02X" % (value, reg, a),
                 self.bus.write_byte_data, a, reg, value & 0xFF)

    def _block(self, reg: int, n: int, addr: Optional[int] = None) -> List[int]:
        a = self.address if addr is None else addr
        data = self._io("burst read of %d bytes from 0x%02X at 0x%02X" % (n, reg, a),
                        self.bus.read_i2c_block_data, a, reg, n)
        if len(data) != n:
            raise ImuError("%s: burst read returned %d bytes, expected %d"
                           % (self.where, len(data), n))
        return list(data)

    def _check_who_am_i(self, reg: int, expected: Tuple[int, ...], hint: Dict[int, str]) -> int:
        value = self._rb(reg)
        if value not in expected:
            extra = hint.get(value, "")
            raise ImuError("%s: WHO_AM_I (register 0x%02X) read 0x%02X, expected %s%s"
                           % (self.where, reg, value, " or ".join("0x%02X" % e for e in expected),
                              extra))
        return value

    # ----------------------------------------------------------------- subclass hooks
    def _probe(self) -> None:
        raise NotImplementedError

    def _configure(self) -> None:
        raise NotImplementedError

    def _read_raw(self) -> Tuple[List[int], List[int], float]:
        """-> accel counts (3), gyro counts (3), temperature deg C (chip frame)."""
        raise NotImplementedError

    def _read_mag(self) -> Optional[List[float]]:
        """-> magnetic field in uT in the accel/gyro chip axes, or None if not fresh."""
        return None

    # ----------------------------------------------------------------- HAL
    def read_chip(self) -> Tuple[float, np.ndarray, np.ndarray, Optional[np.ndarray], float]:
        """Chip-frame SI sample: (t, accel m/s^2, gyro rad/s, mag uT or None, temp C)."""
        if self._needs_init:
            self.stats["reinits"] += 1
            self.mag_ok = False
            self._probe()
            self._configure()
            self._needs_init = False
            self._last_raw, self._same = None, 0
        acc, gyr, temp = self._read_raw()
        raw = tuple(acc) + tuple(gyr)
        if raw == self._last_raw:
            self._same += 1
            if self.stale_reads > 0 and self._same + 1 >= self.stale_reads:
                self.stats["stale"] += 1
                self._needs_init = True
                raise ImuError("%s: accel/gyro data unchanged for %d reads (chip reset or "
                               "asleep?); re-initialising on the next read"
                               % (self.where, self._same + 1))
        else:
            self._last_raw, self._same = raw, 0
            self._t_fresh = self._clock()
        # An unchanged raw sample keeps the time stamp of when it first came:
        # the controller then sees a held sample (not integrated twice) and
        # counts a frozen chip as an IMU failure after loop.imu_stale_s, long before
        # stale_reads above re-initialises it.
        t = self._t_fresh if raw == self._last_raw and self._same > 0 else self._clock()
        mag = None
        if self.mag_ok and self._tick % self.mag_every == 0:
            try:
                m = self._read_mag()
            except ImuError as exc:
                # The magnetometer is optional: this tick has no mag; accel/gyro still count.
                # Recorded (stats, mag_error); after 10 failures in a row it is switched off
                # until the next re-initialisation.
                m = None
                self.stats["mag_errors"] += 1
                self._mag_fail += 1
                self.mag_error = str(exc)
                if self._mag_fail >= 10:
                    self.mag_ok = False
            else:
                self._mag_fail = 0
            if m is not None:
                mag = np.array(m, dtype=float)
                self.stats["mag_samples"] += 1
        self._tick += 1
        self.stats["reads"] += 1
        return (t, np.array(acc, float) * self.accel_scale, np.array(gyr, float) * self.gyro_scale,
                mag, temp)

    def read_uncalibrated(self) -> ImuSample:
        """Body-frame sample without the calibration (used to compute the calibration)."""
        t, a, g, m, temp = self.read_chip()
        c = self.chip_to_body
        return ImuSample(t=t, accel=c @ a, gyro=c @ g, mag=None if m is None else c @ m,
                         temperature=temp)

    def read(self) -> ImuSample:
        t, a, g, m, temp = self.read_chip()
        return ImuSample(t=t, accel=self._m @ a, gyro=self._m @ g - self._bias,
                         mag=None if m is None else self._m @ m, temperature=temp)

    def close(self) -> None:
        if self._own_bus and getattr(self, "bus", None) is not None:
            try:
                self.bus.close()
            except Exception:  # noqa: BLE001
                pass
