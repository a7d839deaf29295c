"""ICM-20948 / MPU-9250 drivers against the I2C register emulator."""
import copy
import math

import numpy as np
import pytest

from hexapod.drivers.calibration import (CalibrationError, ImuCalibration,
                                         imu_calibration_from_samples)
from hexapod.drivers.emulate_imu import emulated_imu_bus
from hexapod.drivers.imu import make_imu
from hexapod.drivers.imu_common import GRAVITY
from hexapod.firmware_py.config import load_yaml_dict, parse_robot_config
from hexapod.hal import Imu, ImuError

CHIPS = ["icm20948", "mpu9250"]


def make_cfg(chip, **imu):
    d = copy.deepcopy(load_yaml_dict())
    d["hardware"]["imu"]["chip"] = chip
    d["imu"].update(imu)
    return parse_robot_config(d)


class Clock:
    def __init__(self):
        self.t = 100.0

    def __call__(self):
        return self.t


def rig(chip, motion=None, **imu):
    clock = Clock()
    kw = {} if motion is None else {"motion": motion}
    bus = emulated_imu_bus(chip, clock=clock, **kw)
    drv = make_imu(make_cfg(chip, **imu), bus=bus, clock=clock, sleep=lambda s: None)
    return drv, bus, clock


def constant(acc, gyr, mag=(20.0, 5.0, -40.0)):
    return lambda t: (acc, gyr, mag)


@pytest.mark.parametrize("chip", CHIPS)
def test_level_still_reads_gravity_and_timestamps(chip):
    imu, bus, clock = rig(chip)
    assert isinstance(imu, Imu)
    clock.t = 123.25
    s = imu.read()
    assert s.t == 123.25
    assert s.accel == pytest.approx([0, 0, GRAVITY], abs=2e-3)
    assert s.gyro == pytest.approx([0, 0, 0], abs=3e-4)      # +-1 LSB emulated noise
    assert s.temperature == pytest.approx(25.0, abs=0.01)
    assert s.mag == pytest.approx([20.0, 5.0, -40.0], abs=0.2)


@pytest.mark.parametrize("chip", CHIPS)
def test_ranges_are_configured_and_scaled(chip):
    # 5 g and 1000 dps only fit the wider ranges: a wrong range setting saturates or mis-scales
    acc, gyr = (5 * GRAVITY, -3 * GRAVITY, 1.0), (math.radians(1000), -1.0, 0.5)
    imu, bus, _ = rig(chip, constant(acc, gyr), accel_range_g=8, gyro_range_dps=2000)
    s = imu.read()
    assert s.accel == pytest.approx(acc, abs=0.01)
    assert s.gyro == pytest.approx(gyr, abs=2e-3)
    narrow, _, _ = rig(chip, constant(acc, gyr), accel_range_g=2, gyro_range_dps=250)
    assert narrow.read().accel[0] < 2.01 * GRAVITY         # saturated at the +-2 g range


def test_icm20948_register_setup():
    imu, bus, _ = rig("icm20948", rate_hz=200, accel_range_g=4, gyro_range_dps=500)
    chip = bus.devices[0x68]
    assert chip.resets == 1 and not chip.regs[0][0x06] & 0x40        # reset, then awake
    assert chip.regs[2][0x00] == 4                                   # 1125 / 5 = 225 Hz >= 200
    assert chip.regs[2][0x01] == (3 << 3) | (1 << 1) | 1             # DLPF ~51 Hz, 500 dps
    assert chip.regs[2][0x14] == (3 << 3) | (1 << 1) | 1             # DLPF ~50 Hz, 4 g
    assert chip.bank == 0 and chip.bypass
    assert imu.odr_hz == pytest.approx(225.0)


def test_mpu9250_register_setup():
    imu, bus, _ = rig("mpu9250", rate_hz=100, accel_range_g=16, gyro_range_dps=1000)
    chip = bus.devices[0x68]
    assert chip.resets == 1
    assert chip.regs[0x19] == 9 and chip.regs[0x1A] == 3 and chip.regs[0x1D] == 3
    assert chip.regs[0x1B] == 2 << 3 and chip.regs[0x1C] == 3 << 3
    assert chip.bypass and imu.mag_adjust[0] == pytest.approx((176 - 128) / 256 + 1)


@pytest.mark.parametrize("driver,emulated,value", [("icm20948", "mpu9250", "MPU-9250"),
                                                   ("mpu9250", "icm20948", "ICM-20948")])
def test_wrong_chip_names_bus_address_and_value(driver, emulated, value):
    bus = emulated_imu_bus(emulated)
    with pytest.raises(ImuError) as err:
        make_imu(make_cfg(driver), bus=bus, sleep=lambda s: None)
    msg = str(err.value)
    assert "/dev/i2c-1" in msg and "0x68" in msg and "WHO_AM_I" in msg and "read 0x00" in msg
    assert "set hardware.imu.chip" in msg and value in msg.split(":", 1)[1]


def test_no_device_at_address_is_a_clear_error():
    d = copy.deepcopy(load_yaml_dict())
    d["hardware"]["imu"]["address"] = 0x69
    with pytest.raises(ImuError, match="0x69.*after 4 attempts"):
        make_imu(parse_robot_config(d), bus=emulated_imu_bus("icm20948"), sleep=lambda s: None)


@pytest.mark.parametrize("chip", CHIPS)
def test_i2c_errors_are_retried_then_reported(chip):
    imu, bus, _ = rig(chip)
    bus.fail_next = 3                      # retries: 3 -> the 4th attempt succeeds
    assert imu.read().accel[2] == pytest.approx(GRAVITY, abs=2e-3)
    assert imu.stats["retries"] == 3
    bus.fail_next = 4
    with pytest.raises(ImuError, match="after 4 attempts"):
        imu.read()
    assert imu.stats["failures"] == 1
    assert imu.read().accel[2] == pytest.approx(GRAVITY, abs=2e-3)   # recovers afterwards


def test_random_i2c_errors_only_ever_raise_imu_error():
    imu, bus, clock = rig("icm20948")
    bus.fail_rate = 0.5
    ok = failed = 0
    for _ in range(300):
        clock.t += 0.005
        try:
            s = imu.read()
            assert s.accel[2] == pytest.approx(GRAVITY, abs=2e-3)
            ok += 1
        except ImuError:
            failed += 1
    assert ok > 0 and failed > 0 and bus.errors_injected > 300


@pytest.mark.parametrize("chip", CHIPS)
def test_magnetometer_data_ready_and_overflow(chip):
    imu, bus, clock = rig(chip, rate_hz=100)
    assert imu.mag_ok, imu.mag_error
    assert imu.read().mag is not None
    assert imu.read().mag is None              # same instant: no new data (DRDY clear)
    clock.t += 0.02
    assert imu.read().mag == pytest.approx([20.0, 5.0, -40.0], abs=0.2)
    bus.devices[0x0C].overflow_next = 1
    clock.t += 0.02
    assert imu.read().mag is None and imu.stats["mag_overflows"] == 1
    clock.t += 0.02
    assert imu.read().mag is not None


def test_missing_magnetometer_is_reported_not_fatal():
    clock = Clock()
    bus = emulated_imu_bus("icm20948", clock=clock, magnetometer=False)
    imu = make_imu(make_cfg("icm20948"), bus=bus, clock=clock, sleep=lambda s: None)
    assert not imu.mag_ok and "magnetometer" in imu.mag_error
    s = imu.read()
    assert s.mag is None and s.accel[2] == pytest.approx(GRAVITY, abs=2e-3)


@pytest.mark.parametrize("chip", CHIPS)
def test_chip_to_body_rotation(chip):
    # chip x points forward (body +y), chip y points left (body -x): rows = body axes in chip axes
    c2b = [[0, -1, 0], [1, 0, 0], [0, 0, 1]]
    acc, gyr, mag = (1.0, 2.0, 9.0), (0.1, 0.2, 0.3), (10.0, 20.0, -30.0)
    imu, _, _ = rig(chip, constant(acc, gyr, mag), chip_to_body=c2b)
    s = imu.read()
    m = np.array(c2b, float)
    assert s.accel == pytest.approx(m @ acc, abs=3e-3)
    assert s.gyro == pytest.approx(m @ gyr, abs=1e-3)
    assert s.mag == pytest.approx(m @ mag, abs=0.3)


@pytest.mark.parametrize("chip", CHIPS)
def test_calibration_levels_and_removes_gyro_bias(chip):
    rng = np.random.default_rng(7)
    tilt_x, tilt_y = math.radians(3.0), math.radians(-2.0)
    g_chip = GRAVITY * np.array([-math.sin(tilt_y) * math.cos(tilt_x), math.sin(tilt_x),
                                 math.cos(tilt_x) * math.cos(tilt_y)])
    bias = np.array([0.01, -0.02, 0.005])

    def motion(t):
        return (g_chip + rng.normal(0, 0.02, 3), bias + rng.normal(0, 0.001, 3), (20, 5, -40))
    imu, _, clock = rig(chip, motion)
    samples = []
    for _ in range(200):
        clock.t += 0.005
        samples.append(imu.read_uncalibrated())
    cal = imu_calibration_from_samples([s.accel for s in samples], [s.gyro for s in samples])
    imu.set_calibration(cal)
    means = np.mean([[*imu.read().accel, *imu.read().gyro] for _ in range(100)], axis=0)
    assert means[:2] == pytest.approx([0, 0], abs=0.02)
    assert means[2] == pytest.approx(np.linalg.norm(g_chip), abs=0.02)
    assert means[3:] == pytest.approx([0, 0, 0], abs=5e-4)
    # reading without calibration still shows the tilt
    assert abs(imu.read_uncalibrated().accel[1]) > 0.3


def test_calibration_refuses_a_moving_robot():
    a = np.tile([0, 0, GRAVITY], (50, 1))
    g = np.zeros((50, 3))
    g[::2, 0] = 0.5
    with pytest.raises(CalibrationError, match="moved"):
        imu_calibration_from_samples(a, g)
    with pytest.raises(CalibrationError, match="tilt"):
        imu_calibration_from_samples(np.tile([0, 5.0, 8.0], (50, 1)), np.zeros((50, 3)))
    assert ImuCalibration().is_identity


@pytest.mark.parametrize("chip", CHIPS)
def test_brownout_frozen_data_is_a_fault_then_reinitialised(chip):
    imu, bus, clock = rig(chip, rate_hz=200)
    assert imu.stale_reads == 50
    for _ in range(60):                        # a live, noisy chip never looks frozen
        clock.t += 0.005
        imu.read()
    bus.devices[0x68].brownout()               # chip back in its power-on (sleeping) state
    errors = []
    for _ in range(60):
        clock.t += 0.005
        try:
            imu.read()
        except ImuError as exc:
            errors.append(str(exc))
            break
    assert errors and "unchanged for 50 reads" in errors[0] and "/dev/i2c-1" in errors[0]
    s = imu.read()                             # re-probe + configure, then data again
    assert imu.stats["reinits"] == 1 and imu.stats["stale"] == 1 and imu.mag_ok
    assert s.accel[2] == pytest.approx(GRAVITY, abs=2e-3)
    assert bus.devices[0x68].resets == 2


def test_noise_free_stuck_value_trips_the_stale_check():
    clock = Clock()
    bus = emulated_imu_bus("icm20948", clock=clock, noise_lsb=0)
    imu = make_imu(make_cfg("icm20948"), bus=bus, clock=clock, sleep=lambda s: None,
                   stale_reads=5)
    for _ in range(4):
        imu.read()
    with pytest.raises(ImuError, match="unchanged for 5 reads"):
        imu.read()


def test_missing_i2c_bus_is_a_clear_error():
    d = copy.deepcopy(load_yaml_dict())
    d["hardware"]["imu"]["i2c_bus"] = 250
    with pytest.raises(ImuError, match="cannot open I2C bus /dev/i2c-250"):
        make_imu(parse_robot_config(d))


def test_a_frozen_chip_keeps_its_time_stamp_so_the_controller_sees_it_stale():
    clock = Clock()
    bus = emulated_imu_bus("icm20948", clock=clock, noise_lsb=0)
    imu = make_imu(make_cfg("icm20948"), bus=bus, clock=clock, sleep=lambda s: None,
                   stale_reads=50)
    clock.t += 0.005
    first = imu.read()
    stamps = []
    for _ in range(10):                       # noise-free: the same raw data every read
        clock.t += 0.01
        stamps.append(imu.read().t)
    assert stamps == [first.t] * 10           # a held sample, not ten fresh ones
