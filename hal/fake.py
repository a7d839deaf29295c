"""In-memory HAL for tests: deterministic, no hardware, no physics.

* ``FakeClock`` -- time only moves when the loop sleeps (or ``advance``).
* ``FakeServoBus`` -- records every update; joints "arrive" at their targets.
* ``FakeImu`` -- a level, motionless robot unless a script says otherwise.
* ``FakeBattery`` -- a fixed voltage.
"""
from typing import Callable, List, Optional, Tuple

import numpy as np

from .errors import BusError, ImuError
from .interfaces import Battery, Clock, FootContacts, Hal, Imu, ServoBus
from .types import BusWriteResult, ImuSample

GRAVITY = 9.80665


class FakeClock(Clock):
    def __init__(self, start: float = 0.0):
        self._t = float(start)
        self.sleeps = 0

    def now(self) -> float:
        return self._t

    def sleep_until(self, deadline: float) -> None:
        self.sleeps += 1
        if deadline > self._t:
            self._t = float(deadline)

    def advance(self, dt: float) -> None:
        if dt < 0:
            raise ValueError("a monotonic clock cannot go back")
        self._t += dt


class FakeServoBus(ServoBus):
    """Keeps the last targets; optional joint limits (6, 3, 2) rad clamp them."""

    def __init__(self, initial: Optional[np.ndarray] = None,
                 limits: Optional[np.ndarray] = None, readback: bool = True):
        self.positions = np.zeros((6, 3)) if initial is None else np.array(initial, float)
        self.limits = None if limits is None else np.asarray(limits, float)
        self.readback = readback
        self.torque = np.zeros((6, 3), bool)
        self.writes: List[Tuple[np.ndarray, float]] = []
        self.fail_next = 0

    def write_joint_targets(self, q: np.ndarray, move_time: float) -> BusWriteResult:
        if self.fail_next > 0:
            self.fail_next -= 1
            raise BusError("fake bus: injected failure")
        q = np.array(q, dtype=float)
        if q.shape != (6, 3) or not np.all(np.isfinite(q)):
            raise ValueError("joint targets must be a finite (6, 3) array, got %r" % (q,))
        clamped = np.zeros((6, 3), bool)
        if self.limits is not None:
            lo, hi = self.limits[..., 0], self.limits[..., 1]
            clamped = (q < lo) | (q > hi)
            q = np.clip(q, lo, hi)
        self.writes.append((q.copy(), float(move_time)))
        self.positions = q
        return BusWriteResult(clamped=clamped, commanded_rad=q.copy())

    def set_torque(self, enabled: bool, joint: Optional[Tuple[int, int]] = None) -> None:
        if joint is None:
            self.torque[:] = enabled
        else:
            self.torque[joint] = enabled

    def read_joint_positions(self) -> Optional[np.ndarray]:
        return self.positions.copy() if self.readback else None


class FakeImu(Imu):
    """``script(t) -> (accel, gyro)`` in the body frame; level and still by default."""

    def __init__(self, clock: Clock,
                 script: Optional[Callable[[float], Tuple[np.ndarray, np.ndarray]]] = None):
        self.clock = clock
        self.script = script
        self.fail_next = 0

    def read(self) -> ImuSample:
        if self.fail_next > 0:
            self.fail_next -= 1
            raise ImuError("fake imu: injected failure")
        t = self.clock.now()
        if self.script is None:
            accel, gyro = np.array([0.0, 0.0, GRAVITY]), np.zeros(3)
        else:
            accel, gyro = self.script(t)
        return ImuSample(t=t, accel=np.asarray(accel, float), gyro=np.asarray(gyro, float),
                         mag=np.array([20.0, 0.0, -40.0]), temperature=25.0)


class FakeBattery(Battery):
    def __init__(self, volts: Optional[float] = 8.0):
        self.volts = volts

    def voltage(self) -> Optional[float]:
        return self.volts


class FakeContacts(FootContacts):
    """``script(t) -> (6,) bool`` foot contacts; all feet down by default."""

    def __init__(self, clock: Clock, script: Optional[Callable[[float], np.ndarray]] = None):
        self.clock = clock
        self.script = script

    def read(self) -> np.ndarray:
        if self.script is None:
            return np.ones(6, bool)
        return np.asarray(self.script(self.clock.now()), bool)


def fake_hal(initial: Optional[np.ndarray] = None, limits: Optional[np.ndarray] = None) -> Hal:
    clock = FakeClock()
    return Hal(clock=clock, servos=FakeServoBus(initial, limits), imu=FakeImu(clock),
               battery=FakeBattery())
