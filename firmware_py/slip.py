"""Slip detection: the body moving down the roof faster than the gait moves it.

What the Muto can sense for this is the IMU (no foot sensors; a joint read-back
takes 2.6 ticks). A slide is an acceleration down the fall line that the
commanded walk does not explain, so the check is a complementary filter on the
body velocity (world frame)::

    a_hp = a - a_slow,  a_slow' = (a - a_slow) / tau_b
                                        (a = R f + g: the IMU's specific force
                                         rotated by the attitude estimate, gravity
                                         removed, less its slow mean)
    v' = a_hp + (v_cmd - v) / tau       (v_cmd = R (vx, vy, 0), the gait's twist)
    r  = (v - v_cmd) . d                (d: the fall line of the support plane)
    D' = max(r, 0) - D / window         (the residual downhill travel, leaky)

and ``D > supervisor.slip_distance_mm`` latches the fault ``slip`` (HOLD: the
walk stops, the feet are held -- no tilt-in of the standing compensation,
``modes.py``). Standing still (gait and body pose still for ``STILL_AFTER`` s) the
gait's sway and the attitude filter's lag are gone: the travel counted from then
on has the limit ``slip_distance_still_mm``: a slow slide (a = g (sin a - mu cos a), 0.4 m/s^2
on 6/12 at mu 0.45) is seen standing, not walking. The attitude estimate's tilt error reads as an acceleration
(0.17 m/s^2 per degree): ~1 deg steady (IMU misalignment, bias) and 3-5 deg
while the Mahony filter lags the body over a valley or a ridge; the slow mean
(``slip_bias_s``) takes the steady part and most of the lag out. ``tau``
(``slip_tau_s``) makes the velocity follow the kinematics at low frequency:
the gait's sway stays out, an onset comes through; ``window`` (``slip_window_s``) turns a residual into a distance
so that short bursts (a touch-down, the body's tilt at the walk start) do not
trip it.

What it cannot see: a slide at constant speed is no acceleration. It detects
the break-away (a foot or the robot starting to slide, tipping) and fast
slides; a slow creep below ~0.1 m/s, or a slide already under way when the
robot became ready, passes. Measured delays and false alarms: docs/method.md
("Slip detection").
"""
import math
from typing import Any, Optional, Tuple

import numpy as np

G = 9.80665
MIN_SLOPE = math.sin(math.radians(2.0))   # flatter than this has no fall line to slide down
STILL_AFTER = 3.0       # s of gait and body pose standing still: the standing limit applies
# (the attitude filter settles for ~1 s after the body moved: its lag reads as an
# acceleration that a shorter wait counts as a slide)


class SlipState:
    """The filter state (mutable, updated in place)."""

    __slots__ = ("v", "a_slow", "dist", "dist_still", "active", "still", "pose")

    def __init__(self) -> None:
        self.v = [0.0, 0.0, 0.0]        # m/s, estimated body velocity, world
        self.a_slow = [0.0, 0.0, 0.0]   # m/s^2, slow mean of the world acceleration
        self.dist = 0.0                 # m, leaky residual downhill travel
        self.dist_still = 0.0           # m, the same since STILL_AFTER of standing still
        self.active = False             # the filter has been initialised on the feet
        self.still = 0.0                # s since the gait and the body pose last moved
        self.pose: Any = None           # the body pose last tick (immutable)

    def copy(self) -> "SlipState":
        c = SlipState()
        for k in self.__slots__:
            setattr(c, k, getattr(self, k))
        c.v, c.a_slow = list(self.v), list(self.a_slow)
        return c


def reset(s: SlipState) -> None:
    s.v = [0.0, 0.0, 0.0]
    s.a_slow = [0.0, 0.0, 0.0]
    s.dist = s.dist_still = s.still = 0.0
    s.active = False


def update(p, s: SlipState, accel: Optional[np.ndarray], rows, vx: float, vy: float,
           walking: bool, fall_line: Tuple[float, float, float, float], dt: float) -> bool:
    """One tick (on the feet, attitude valid): ``p`` the supervisor config, ``accel`` the
    IMU's specific force (body frame; None: no sample, nothing integrated), ``rows`` body
    -> world (the attitude, ``R.tolist()``), (vx, vy) the gait's twist, ``walking`` the
    gait is active or the body pose moved (the posture compensation tilting in after a
    stop is no standing still), ``fall_line`` the support's (``slope.Support.fall_line``:
    unit, body frame, and sin(pitch)). True if the residual downhill travel is beyond its
    limit (sliding).

    The filter runs in the world frame: across a ridge the fall line turns round, and a
    filter on its components would carry the old line's memory onto the new one."""
    s.still = 0.0 if walking else s.still + dt
    if accel is None or dt <= 0.0:
        return over(p, s)
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = rows
    # the commanded body velocity in the world (the twist is in the body's nominal frame)
    vcx = r00 * vx + r01 * vy
    vcy = r10 * vx + r11 * vy
    vcz = r20 * vx + r21 * vy
    fx, fy, fz = accel.tolist()
    ax = r00 * fx + r01 * fy + r02 * fz
    ay = r10 * fx + r11 * fy + r12 * fz
    az = r20 * fx + r21 * fy + r22 * fz - G
    m, v = s.a_slow, s.v
    if not s.active:
        s.v, s.a_slow = [vcx, vcy, vcz], [ax, ay, az]
        s.dist = s.dist_still = 0.0
        s.active = True
        return False
    kb = min(1.0, dt / p.slip_bias)
    m[0] += (ax - m[0]) * kb
    m[1] += (ay - m[1]) * kb
    m[2] += (az - m[2]) * kb
    k = dt / p.slip_tau
    v[0] += (ax - m[0]) * dt + (vcx - v[0]) * k
    v[1] += (ay - m[1]) * dt + (vcy - v[1]) * k
    v[2] += (az - m[2]) * dt + (vcz - v[2]) * k
    dx, dy, dz, h = fall_line
    r = 0.0
    if h > MIN_SLOPE:
        ex, ey, ez = v[0] - vcx, v[1] - vcy, v[2] - vcz
        # the residual velocity . the fall line (world: R d_body)
        r = (ex * (r00 * dx + r01 * dy + r02 * dz) + ey * (r10 * dx + r11 * dy + r12 * dz)
             + ez * (r20 * dx + r21 * dy + r22 * dz))
    r = r * dt if r > 0.0 else 0.0
    leak = dt / p.slip_window
    s.dist += r - s.dist * leak
    s.dist_still = s.dist_still + r - s.dist_still * leak if s.still >= STILL_AFTER else 0.0
    return s.dist > p.slip_distance or s.dist_still > p.slip_distance_still    # = over()


def over(p, s: SlipState) -> bool:
    """The residual downhill travel is beyond the walking limit, or, counted since the
    robot stands still, beyond the standing one."""
    return s.dist > p.slip_distance or s.dist_still > p.slip_distance_still
