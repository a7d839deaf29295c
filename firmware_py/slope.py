"""The support plane and the roof slope: tipping relative to the feet, pitch against gravity.

A roof robot's body is tilted against gravity by the roof itself; that is not
a tipping robot. Two quantities are kept apart (issue 11):

* ``Support.tilt`` -- the body's tilt relative to the plane through the
  supporting feet (the commanded stance feet, nominal frame, after the body
  pose): what a tipping check compares with ``supervisor.tilt_crouch_deg`` /
  ``tilt_sit_deg``. With the plane gait this is the posture compensation tilt;
  with foothold offsets (touch-down, a foothold source) the plane is fitted
  through the feet. A robot that really tips about a support edge is caught by
  the stability margin (``stability.py``, the CoG projected along gravity over
  the support polygon: fault ``margin``), which is support-relative by
  construction.
* ``Support.pitch`` -- the support plane's tilt against gravity (IMU attitude):
  the estimated roof pitch, checked against the rated pitch
  (``supervisor.rated_pitch_deg``: fault ``slope``) and the sit limit
  (``supervisor.slope_sit_deg``: fault ``tilt``).
* ``Support.downhill`` -- the fall line in the support plane, as a unit (x, y)
  vector of the nominal body frame (the frame of the gait's twist): beyond the
  rated pitch only the uphill component of the commanded walk is kept and the yaw
  rate dropped (``uphill_only``); beyond the (lower) turning and traversing ratings a
  turn, or a walk whose path crosses the slope too steeply (``across``), is refused;
  ``Support.fall_line`` in the body frame is what slip detection projects on
  (``slip.py``).

Off the feet (disarmed, calibrating, standing up) the body lies or stands
parallel to its support: the normal is the body's z axis.
"""
import math
from typing import NamedTuple, Tuple

import numpy as np

MIN_SPEED = 1e-4           # m/s, a walk slower than this is no walk (uphill_only)
E_Z = (0.0, 0.0, 1.0)
Vec3 = Tuple[float, float, float]


class Support(NamedTuple):
    """The support plane seen from the body. Only what every tick needs is computed; the
    fall line in the twist's frame (``downhill``) is derived when it is asked for."""
    tilt: float = 0.0                        # rad, body z vs the support plane normal
    pitch: float = 0.0                       # rad, support plane vs horizontal (roof pitch)
    normal: Vec3 = E_Z                       # support plane normal, body frame
    gravity: Vec3 = (0.0, 0.0, -1.0)         # gravity direction, body frame
    pose: Tuple[float, float] = (0.0, 0.0)   # (rx, ry) body pose tilt (nominal -> body)

    @property
    def fall_line(self) -> Tuple[float, float, float, float]:
        """(dx, dy, dz, h): the unit fall line (gravity projected onto the support
        plane), body frame, and h = sin(pitch); (0, 0, 0, 0) on level support."""
        gx, gy, gz = self.gravity
        nx, ny, nz = self.normal
        k = gx * nx + gy * ny + gz * nz
        dx, dy, dz = gx - k * nx, gy - k * ny, gz - k * nz
        h = math.sqrt(dx * dx + dy * dy + dz * dz)
        if h <= 1e-9:
            return 0.0, 0.0, 0.0, 0.0
        return dx / h, dy / h, dz / h, h

    @property
    def downhill(self) -> Tuple[float, float]:
        """Unit fall line, (x, y) of the nominal frame (the twist's); (0, 0) level."""
        dx, dy, dz, h = self.fall_line
        rx, ry = self.pose
        cx, sx, cy, sy = math.cos(rx), math.sin(rx), math.cos(ry), math.sin(ry)
        # nominal = Rp body, Rp = Ry(ry) Rx(rx) (kinematics.rotation_xyz, rz = 0)
        ux = cy * dx + sy * sx * dy + sy * cx * dz
        uy = cx * dy - sx * dz
        n = math.hypot(ux, uy)
        return (ux / n, uy / n) if h > 0.0 and n > 1e-9 else (0.0, 0.0)


LEVEL = Support()


def support_normal(feet: np.ndarray, stance: np.ndarray) -> Vec3:
    """Unit normal (+z side) of the plane through the stance feet (least squares), in the
    frame of ``feet``; the frame's z axis with fewer than 3 stance feet or all at one
    height.

    The plane z = c + gx x + gy y from its normal equations about the feet's centroid,
    in plain floats (at most 6 feet, every tick: a ``lstsq`` costs ten times more);
    ``lstsq`` (the minimum-norm answer) where the feet are (nearly) in a line."""
    f = feet[stance].tolist()
    n = len(f)
    if n < 3:
        return E_Z
    zs = [p[2] for p in f]
    if max(zs) - min(zs) < 1e-6:
        return E_Z
    cx = sum(p[0] for p in f) / n
    cy = sum(p[1] for p in f) / n
    cz = sum(zs) / n
    sxx = sxy = syy = sxz = syz = 0.0
    for x, y, z in f:
        x, y, z = x - cx, y - cy, z - cz
        sxx += x * x
        sxy += x * y
        syy += y * y
        sxz += x * z
        syz += y * z
    det = sxx * syy - sxy * sxy
    if det > 1e-9 * (sxx + syy) ** 2:
        gx = (syy * sxz - sxy * syz) / det
        gy = (sxx * syz - sxy * sxz) / det
    else:                              # the feet in a line: the minimum-norm plane
        a = np.array([[p[0], p[1], 1.0] for p in f])
        (gx, gy, _), *_ = np.linalg.lstsq(a, np.array(zs), rcond=None)
    k = 1.0 / math.sqrt(float(gx) ** 2 + float(gy) ** 2 + 1.0)
    return (-float(gx) * k, -float(gy) * k, k)


def support(up: Vec3, n_nominal: Vec3, rx: float, ry: float) -> Support:
    """The support seen from the body: ``up`` the world's z axis in the body frame (the
    attitude estimate's third row, ``R[2]``), ``n_nominal`` the support normal in the
    nominal frame, (rx, ry) the body pose tilt (nominal -> body:
    ``kinematics.body_pose_feet``). Plain floats: it runs every tick."""
    ux, uy, uz = up
    nx, ny, nz = n_nominal
    if rx == 0.0 and ry == 0.0:
        bx, by, bz = nx, ny, nz
    else:
        cx, sx, cy, sy = math.cos(rx), math.sin(rx), math.cos(ry), math.sin(ry)
        # n_body = Rp^T n_nominal, Rp = Ry(ry) Rx(rx) =
        #   [[cy, sy sx, sy cx], [0, cx, -sx], [-sy, cy sx, cy cx]]
        bx = cy * nx - sy * nz
        by = sy * sx * nx + cx * ny + cy * sx * nz
        bz = sy * cx * nx - sx * ny + cy * cx * nz
    c = ux * bx + uy * by + uz * bz                 # cos(pitch)
    tilt = math.acos(bz if bz < 1.0 else 1.0)
    pitch = math.acos(c if -1.0 < c < 1.0 else (1.0 if c >= 1.0 else -1.0))
    return Support(tilt, pitch, (bx, by, bz), (-ux, -uy, -uz), (rx, ry))


def across(sup: Support, vx: float, vy: float) -> float:
    """How much the walk (vx, vy), nominal frame, crosses the fall line: the sine of the
    angle between them (0: straight up or down, 1: along the contour; 0 for no walk or
    level support). The roof's slope across the walking direction is then
    ``asin(sin(pitch) * across)``: beyond ``supervisor.rated_across_pitch_deg`` such a walk
    is refused (fault ``slope_across``) -- along the contour and diagonally the robot
    slides down the roof (50 mm or more per metre in the envelope, docs/results.md
    "Envelope"), straight up and down it does not. The controller gives it the plane of
    the six footholds, not the stance tripod's (which turns sideways over a crease:
    ``controller._support``)."""
    dx, dy = sup.downhill
    v = math.hypot(vx, vy)
    if v <= 0.0:
        return 0.0
    return abs(vy * dx - vx * dy) / v


def uphill_only(sup: Support, vx: float, vy: float) -> Tuple[float, float]:
    """The walk (vx, vy), nominal frame, reduced to its uphill component: beyond the
    rated pitch the robot may only walk toward the ridge. Walking downhill makes the
    slope worse; walking along the contour and diagonally up, and turning (the caller
    drops the yaw rate), tipped or slid the robot off an 8/12 roof in the envelope
    (docs/results.md "Envelope after part A")."""
    dx, dy = sup.downhill
    up = -(vx * dx + vy * dy)
    if up < MIN_SPEED:
        return 0.0, 0.0                 # nothing uphill in it: no walk (the gait stops)
    return -up * dx, -up * dy
