"""MPU-9250 9-axis IMU on I2C (smbus2), with the AK8963 magnetometer through bypass.

Register facts: muto-hardware.md; filter tables: MPU-9250 register map
(RM-MPU-9250A-00) CONFIG / ACCEL_CONFIG2. Sequence:

1. WHO_AM_I (0x75) must read 0x71 (0x73 = MPU-9255, accepted; 0xEA = an
   ICM-20948: config hint);
2. PWR_MGMT_1 (0x6B) = 0x80 (reset), wait, = 0x01 (PLL clock);
3. CONFIG (0x1A) gyro DLPF, SMPLRT_DIV (0x19): rate = 1000 / (1 + div) Hz,
   GYRO_CONFIG (0x1B) range, ACCEL_CONFIG (0x1C) range, ACCEL_CONFIG2 (0x1D)
   accel DLPF; the low-pass settings nearest ``hardware.imu.dlpf_hz``;
4. USER_CTRL (0x6A) I2C master off, INT_PIN_CFG (0x37) = 0x02 bypass;
   AK8963 at 0x0C: WIA (0x00) = 0x48, fuse-ROM mode to read the sensitivity
   adjustment ASA (0x10..0x12), then CNTL1 (0x0A) = 0x16 (16 bit, 100 Hz).

Each sample: one 14-byte burst from 0x3B: accel, temp, gyro (big-endian).
Magnetometer: one 8-byte burst ST1..ST2 (0x02..0x09), used only if ST1.DRDY is
set and ST2.HOFL is clear, scaled by ``(ASA - 128) / 256 + 1``. AK8963 axes
relative to the accel/gyro axes: x and y swapped, z inverted.
"""
import math
from typing import List, Optional, Tuple

from .imu_common import (ACCEL_FS_BITS, GYRO_FS_BITS, MAG_ADDRESS, MAG_UT_PER_LSB, I2cImu,
                         nearest_setting, s16)

WHO_AM_I = 0x75
WHO_AM_I_VALUES = (0x71, 0x73)
SMPLRT_DIV = 0x19
CONFIG = 0x1A
GYRO_CONFIG = 0x1B
ACCEL_CONFIG = 0x1C
ACCEL_CONFIG2 = 0x1D
INT_PIN_CFG = 0x37
ACCEL_XOUT_H = 0x3B
TEMP_OUT_H = 0x41
GYRO_XOUT_H = 0x43
USER_CTRL = 0x6A
PWR_MGMT_1 = 0x6B
PWR_MGMT_2 = 0x6C
# AK8963
AK_WIA = 0x00
AK_WIA_VALUE = 0x48
AK_ST1 = 0x02
AK_ST2 = 0x09
AK_CNTL1 = 0x0A
AK_ASAX = 0x10
AK_MODE_16BIT_100HZ = 0x16
AK_FUSE_ROM = 0x0F

BASE_RATE_HZ = 1000.0           # with the DLPF enabled (DLPF_CFG 1..6)
GYRO_DLPF_HZ = {1: 184.0, 2: 92.0, 3: 41.0, 4: 20.0, 5: 10.0, 6: 5.0}
ACCEL_DLPF_HZ = {1: 218.1, 2: 99.0, 3: 44.8, 4: 21.2, 5: 10.2, 6: 5.05}
TEMP_SENSITIVITY = 333.87
TEMP_OFFSET = 21.0


class Mpu9250(I2cImu):
    CHIP = "MPU-9250"

    def _probe(self) -> None:
        hint = {0x70: " (an MPU-6500 has no magnetometer; not supported)",
                0xFF: " (nothing answering properly: wiring / address?)"}
        if self._rb(WHO_AM_I) not in WHO_AM_I_VALUES:
            try:   # an ICM-20948 answers WHO_AM_I at 0x00 (bank 0)
                if self._rb(0x00) == 0xEA:
                    hint = {k: " (register 0x00 reads 0xEA: an ICM-20948, set "
                               "hardware.imu.chip: icm20948)" for k in range(256)}
            except Exception:  # noqa: BLE001 - only a hint
                pass
        self.who_am_i = self._check_who_am_i(WHO_AM_I, WHO_AM_I_VALUES, hint)

    def _configure(self) -> None:
        self._wb(PWR_MGMT_1, 0x80)
        self._sleep(0.1)
        self._wb(PWR_MGMT_1, 0x01)
        self._sleep(0.05)
        self._wb(PWR_MGMT_2, 0x00)
        self.gyro_dlpf = nearest_setting(GYRO_DLPF_HZ, self.dlpf_hz)
        self.accel_dlpf = nearest_setting(ACCEL_DLPF_HZ, self.dlpf_hz)
        div = int(min(255, max(0, math.floor(BASE_RATE_HZ / self.rate_hz - 1 + 1e-9))))
        self.odr_hz = BASE_RATE_HZ / (1 + div)
        self._wb(CONFIG, self.gyro_dlpf)
        self._wb(SMPLRT_DIV, div)
        self._wb(GYRO_CONFIG, GYRO_FS_BITS[self.gyro_range_dps] << 3)   # FCHOICE_B = 00
        self._wb(ACCEL_CONFIG, ACCEL_FS_BITS[self.accel_range_g] << 3)
        self._wb(ACCEL_CONFIG2, self.accel_dlpf)                      # ACCEL_FCHOICE_B = 0
        self.mag_adjust = [1.0, 1.0, 1.0]
        if self.use_mag:
            self._setup_mag()

    def _setup_mag(self) -> None:
        from hexapod.hal.errors import ImuError
        try:
            self._wb(USER_CTRL, 0x00)
            self._wb(INT_PIN_CFG, 0x02)
            wia = self._rb(AK_WIA, MAG_ADDRESS)
            if wia != AK_WIA_VALUE:
                self.mag_error = ("AK8963 WIA at 0x0C read 0x%02X, expected 0x%02X"
                                  % (wia, AK_WIA_VALUE))
                return
            self._wb(AK_CNTL1, 0x00, MAG_ADDRESS)
            self._sleep(0.01)
            self._wb(AK_CNTL1, AK_FUSE_ROM, MAG_ADDRESS)
            self._sleep(0.01)
            asa = self._block(AK_ASAX, 3, MAG_ADDRESS)
            self.mag_adjust = [(a - 128) / 256.0 + 1.0 for a in asa]
            self._wb(AK_CNTL1, 0x00, MAG_ADDRESS)
            self._sleep(0.01)
            self._wb(AK_CNTL1, AK_MODE_16BIT_100HZ, MAG_ADDRESS)
            self.mag_ok = True
        except ImuError as exc:
            self.mag_error = "magnetometer not available: %s" % exc

    def _read_raw(self) -> Tuple[List[int], List[int], float]:
        d = self._block(ACCEL_XOUT_H, 14)
        acc = [s16(d[0], d[1]), s16(d[2], d[3]), s16(d[4], d[5])]
        temp = s16(d[6], d[7]) / TEMP_SENSITIVITY + TEMP_OFFSET
        gyr = [s16(d[8], d[9]), s16(d[10], d[11]), s16(d[12], d[13])]
        return acc, gyr, temp

    def _read_mag(self) -> Optional[List[float]]:
        d = self._block(AK_ST1, 8, MAG_ADDRESS)     # ST1, HXL..HZH, ST2
        if not d[0] & 0x01:
            return None
        if d[7] & 0x08:
            self.stats["mag_overflows"] += 1
            return None
        m = [s16(d[2 + 2 * k], d[1 + 2 * k]) * MAG_UT_PER_LSB * self.mag_adjust[k]
             for k in range(3)]
        return [m[1], m[0], -m[2]]
