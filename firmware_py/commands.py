"""Operator commands for the controller: a body twist plus mode requests.

A command is plain data. It carries the HAL-clock time it was issued (``t``)
and a lifetime (``ttl``): **a walk command never outlives its source** -- once
``now - t > ttl`` (capped by ``cfg.loop.command_ttl_max_s``) the controller
treats the twist as zero (the gait ramps down
and stops on its neutral footholds). A source that keeps the robot walking
must therefore keep re-sending (e.g. a joystick at 10-50 Hz).

Modes (``mode``):
    None       -- just the twist (walk when non-zero, stand when zero)
    "arm"      -- disarmed -> calibrating IMU -> standing up -> ready
    "sit"      -- stop walking, sit down, then disarm
    "disarm"   -- torque off at once (emergency stop; the robot drops)
    "reset"    -- clear latched faults (only honoured when not walking)
    "fail_leg" -- mark ``leg`` failed: five-leg gait with that leg parked
A mode request is acted on once per command object (re-sending the same object
does not re-trigger it).
"""
import math
from dataclasses import dataclass
from typing import Optional

MODES = (None, "arm", "sit", "disarm", "reset", "fail_leg")


@dataclass(frozen=True)
class Command:
    vx: float = 0.0          # m/s, body +x (right)
    vy: float = 0.0          # m/s, body +y (forward)
    yaw_rate: float = 0.0    # rad/s, counter-clockwise seen from above
    mode: Optional[str] = None
    t: float = 0.0           # HAL clock time the command was issued, s
    ttl: Optional[float] = None   # s; None: cfg.loop.command_ttl
    leg: int = -1            # for mode "fail_leg"

    def __post_init__(self):
        if self.mode not in MODES:
            raise ValueError("unknown command mode %r (expected one of %s)"
                             % (self.mode, ", ".join(str(m) for m in MODES)))
        for name in ("vx", "vy", "yaw_rate", "t"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError("command %s must be finite, got %r" % (name, getattr(self, name)))
        if self.ttl is not None and not self.ttl > 0:
            raise ValueError("command ttl must be > 0 s, got %r" % (self.ttl,))
        if self.mode == "fail_leg" and not 0 <= self.leg < 6:
            raise ValueError("fail_leg needs a leg index 0..5, got %r" % (self.leg,))

    def expired(self, now: float, default_ttl: float, max_ttl: float = math.inf) -> bool:
        """True once the command is older than its ttl (default ``default_ttl``),
        never later than ``max_ttl`` (config ``loop.command_ttl_max_s``)."""
        ttl = default_ttl if self.ttl is None else min(self.ttl, max_ttl)
        return now - self.t > ttl

    @property
    def moving(self) -> bool:
        return self.vx != 0.0 or self.vy != 0.0 or self.yaw_rate != 0.0


def walk(vx: float = 0.0, vy: float = 0.0, yaw_rate: float = 0.0, t: float = 0.0,
         ttl: Optional[float] = None) -> Command:
    return Command(vx=vx, vy=vy, yaw_rate=yaw_rate, t=t, ttl=ttl)
