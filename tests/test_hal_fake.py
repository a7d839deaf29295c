"""The in-memory HAL honours the interface contracts the loop relies on."""
import numpy as np
import pytest

from hexapod.hal import BusError, Clock, Imu, ServoBus
from hexapod.hal.fake import FakeClock, FakeServoBus, fake_hal


def test_fake_clock_sleeps_to_absolute_deadline():
    c = FakeClock(10.0)
    c.sleep_until(10.5)
    assert c.now() == 10.5
    c.sleep_until(10.2)          # past deadline: returns at once, time never goes back
    assert c.now() == 10.5
    with pytest.raises(ValueError):
        c.advance(-1)


def test_fake_bus_clamps_and_reports(robot):
    bus = FakeServoBus(limits=robot.limits_per_joint)
    q = np.tile(robot.standing_pose, (6, 1))
    q[3, 1] = 3.0
    res = bus.write_joint_targets(q, 0.01)
    assert res.clamped[3, 1] and res.clamped.sum() == 1
    assert res.commanded_rad[3, 1] == pytest.approx(robot.joint_limits[1, 1])
    assert np.allclose(bus.read_joint_positions(), res.commanded_rad)
    with pytest.raises(ValueError):
        bus.write_joint_targets(np.full((6, 3), np.nan), 0.01)
    bus.fail_next = 1
    with pytest.raises(BusError):
        bus.write_joint_targets(q, 0.01)


def test_fake_imu_reads_gravity_on_body_z():
    hal = fake_hal()
    s = hal.imu.read()
    assert s.accel[2] == pytest.approx(9.80665) and np.allclose(s.gyro, 0)
    assert isinstance(hal.clock, Clock) and isinstance(hal.imu, Imu)
    assert isinstance(hal.servos, ServoBus)


def test_abstract_interfaces_cannot_be_instantiated():
    with pytest.raises(TypeError):
        ServoBus()
    with pytest.raises(TypeError):
        Imu()
