"""``make_imu``: the I2C IMU driver the config names (ICM-20948 or MPU-9250).

Its own module so that the chip drivers (which build on ``imu_common``) and
their common base never import each other.
"""
from typing import Any, Optional

from hexapod.hal.errors import ImuError

from .icm20948 import Icm20948
from .imu_common import I2cImu, ImuCalibration
from .mpu9250 import Mpu9250


def make_imu(cfg, bus: Any = None, calibration: Optional[ImuCalibration] = None,
             **kw: Any) -> I2cImu:
    """The driver ``cfg.imu_hardware.chip`` names."""
    chip = cfg.imu_hardware.chip
    if chip == "icm20948":
        return Icm20948(cfg, bus=bus, calibration=calibration, **kw)
    if chip == "mpu9250":
        return Mpu9250(cfg, bus=bus, calibration=calibration, **kw)
    raise ImuError("unknown IMU chip %r (hardware.imu.chip: icm20948 | mpu9250)" % (chip,))
