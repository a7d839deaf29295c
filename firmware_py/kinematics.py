r"""Leg and body kinematics (paper section 2.1, eq. 1-9), for the real Muto joints.

Frames
------
Body frame {c} (paper Fig. 1a): origin at the body centre in the plane of the
coxa joints, **+x right, +y forward, +z up** (right-handed)::

                 +y (forward)
                  ^
         LF  5    |    0  RF          leg index / vendor order:
            \     |     /             0 RF, 1 RM, 2 RR, 3 LR, 4 LM, 5 LF
       LM 4 ------+------ 1 RM  --> +x (right)
            /           \
         LR  3          2  RR

Each leg has a coxa rotation axis (the "hip") at ``mount + coxa_axis_offset``
along its yaw ``beta`` (paper eq. 3: a planar rigid transform). In the leg's
vertical plane, seen from behind the leg looking outward::

        hip ---L1(coxa)--- femur axis
                              \  phi_f = femur elevation  = -q_femur
                        L2     \
                                knee
                                 |  tibia, at q_tibia = 0 perpendicular to the femur
                         L3      |
                                foot            z_foot = L2 sin phi_f + L3 sin phi_t

Model joint angles (rad) are the vendor command convention:

* coxa  ``q_c``: + turns the leg counter-clockwise seen from above (about +z);
* femur ``q_f``: + lowers the femur;
* tibia ``q_t``: + opens the knee (foot moves outward).

All-zero pose: coxa straight out, femur horizontal, tibia straight down. The
tibia's absolute elevation is ``phi_t = -q_f + q_t - pi/2``.

DH parameters used here (standard DH, ``M = Rz(theta) Tz(d) Tx(a) Rx(alpha)``;
the paper's Table 1 has the same structure but its eq. (1) misprints the third
column, which must read ``s_theta s_alpha, -c_theta s_alpha``)::

    joint   theta            d    a     alpha
    coxa    q_c              0    L1    -pi/2
    femur   q_f              0    L2     0
    tibia   pi/2 - q_t       0    L3     0

preceded by the body-to-hip transform of eq. (3) (yaw ``beta``, position of
the hip). ``leg_fk_dh`` evaluates this chain literally; ``legs_fk`` is the
equivalent closed form (the paper's eq. 15) used every tick.

Inverse kinematics (eq. 4-9, adapted): the coxa angle is the azimuth of the
foot in the leg frame (eq. 4-5), then the femur/tibia pair is a planar
two-link problem solved with the law of cosines (eq. 8-9), knee-up branch.
With the joint limits the knee-up solution is unique; a foot tucked in behind
the coxa axis is handled by the flipped-azimuth branch.

Rotations: ``rotation_xyz(rx, ry, rz) = Rz(rz) Ry(ry) Rx(rx)``, the paper's
eq. (10) with phi = rx, delta = ry, omega = rz. With +y forward, **pitch** is
rotation about x (nose up positive) and **roll** is rotation about y (right
side down positive).
"""
import math
from dataclasses import dataclass
from typing import Dict, Optional, Sequence

import numpy as np

from hexapod.hal.types import Vector

HALF_PI = 0.5 * math.pi
_TWO_PI = 2.0 * math.pi
_REACH_TOL = 1e-12   # m, numerical slack on the reachable band
_LIMIT_TOL = 1e-9    # rad, numerical slack on joint limits


class IKError(ValueError):
    """A foot target has no valid joint solution."""

    def __init__(self, leg: int, target: np.ndarray, reason: str):
        self.leg = leg
        self.target = np.array(target, float)
        self.reason = reason
        super().__init__("leg %d: %s (target %s m)" % (leg, reason, np.round(self.target, 5)))


class UnreachableError(IKError):
    """The target is outside the annulus the femur + tibia can reach."""


class JointLimitError(IKError):
    """The target is reachable only with a joint beyond its limit."""


@dataclass(frozen=True)
class IKResult:
    """Result of the all-legs IK used in the control loop.

    angles      -- (6, 3) rad, always finite and inside the joint limits: an
                   unreachable target is replaced by the nearest point on its
                   ray that the leg can reach, then every joint is clamped
    reachable   -- (6,) bool, the target itself is within reach
    in_limits   -- (6,) bool, the exact solution respects the joint limits
    """

    angles: np.ndarray
    reachable: np.ndarray
    in_limits: np.ndarray

    @property
    def ok(self) -> np.ndarray:
        return self.reachable & self.in_limits

    @property
    def all_ok(self) -> bool:
        return bool(np.all(self.reachable & self.in_limits))


# --------------------------------------------------------------------------- rotations

def rot_x(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rotation_xyz(rx: float, ry: float, rz: float) -> np.ndarray:
    """Paper eq. (10): R_sc = Rz(omega) Ry(delta) Rx(phi); maps {c} vectors into {s}."""
    cx, sx = math.cos(rx), math.sin(rx)
    cy, sy = math.cos(ry), math.sin(ry)
    cz, sz = math.cos(rz), math.sin(rz)
    return np.array([
        [cz * cy, cz * sy * sx - sz * cx, cz * sy * cx + sz * sx],
        [sz * cy, sz * sy * sx + cz * cx, sz * sy * cx - cz * sx],
        [-sy, cy * sx, cy * cx],
    ])


def rotation_rows_xy(rx: float, ry: float, rz: float = 0.0):
    """The first two rows of ``rotation_xyz(rx, ry, rz)`` as tuples of floats (the same
    numbers, without building the array: per-tick code that needs a few entries)."""
    cx, sx = math.cos(rx), math.sin(rx)
    cy, sy = math.cos(ry), math.sin(ry)
    cz, sz = math.cos(rz), math.sin(rz)
    return ((cz * cy, cz * sy * sx - sz * cx, cz * sy * cx + sz * sx),
            (sz * cy, sz * sy * sx + cz * cx, sz * sy * cx - cz * sx))


def angles_xyz(r: np.ndarray) -> np.ndarray:
    """Inverse of ``rotation_xyz``: (rx, ry, rz) with ry in [-pi/2, pi/2]."""
    ry = math.asin(max(-1.0, min(1.0, -r[2, 0])))
    rx = math.atan2(r[2, 1], r[2, 2])
    rz = math.atan2(r[1, 0], r[0, 0])
    return np.array([rx, ry, rz])


def dh_matrix(theta: float, d: float, a: float, alpha: float) -> np.ndarray:
    """Standard DH link transform (paper eq. 1, with its third column corrected)."""
    ct, st = math.cos(theta), math.sin(theta)
    ca, sa = math.cos(alpha), math.sin(alpha)
    return np.array([
        [ct, -st * ca, st * sa, a * ct],
        [st, ct * ca, -ct * sa, a * st],
        [0.0, sa, ca, d],
        [0.0, 0.0, 0.0, 1.0],
    ])


# --------------------------------------------------------------------------- forward

def _geometry_arrays(robot):
    g = robot.geometry
    return g.hips, g.yaws, g.coxa, g.femur, g.tibia


def leg_fk_dh(robot, leg: int, angles: Sequence[float]) -> np.ndarray:
    """Foot position in {c} by the literal DH chain of eq. (2)-(3). Reference only."""
    g = robot.geometry
    lg = g.legs[leg]
    qc, qf, qt = (float(a) for a in angles)
    t_body_hip = np.eye(4)
    t_body_hip[:3, :3] = rot_z(lg.yaw)
    t_body_hip[:3, 3] = lg.hip
    chain = (t_body_hip @ dh_matrix(qc, 0.0, g.coxa, -HALF_PI)
             @ dh_matrix(qf, 0.0, g.femur, 0.0) @ dh_matrix(HALF_PI - qt, 0.0, g.tibia, 0.0))
    return chain[:3, 3].copy()


def legs_fk(robot, q: np.ndarray) -> np.ndarray:
    """Closed-form FK (eq. 15) for all legs: (6, 3) joint angles -> (6, 3) feet in {c}, m."""
    hips, yaws, l1, l2, l3 = _geometry_arrays(robot)
    q = np.asarray(q, float)
    qc, qf, qt = q[:, 0], q[:, 1], q[:, 2]
    phi_f = -qf
    phi_t = -qf + qt - HALF_PI
    r = l1 + l2 * np.cos(phi_f) + l3 * np.cos(phi_t)
    z = l2 * np.sin(phi_f) + l3 * np.sin(phi_t)
    az = yaws + qc
    out = np.empty((q.shape[0], 3))
    out[:, 0] = hips[:, 0] + r * np.cos(az)
    out[:, 1] = hips[:, 1] + r * np.sin(az)
    out[:, 2] = hips[:, 2] + z
    return out


def leg_fk(robot, leg: int, angles: Sequence[float]) -> np.ndarray:
    """Foot position (3,) in {c}, m, of one leg for joint angles (coxa, femur, tibia) rad."""
    q = np.zeros((6, 3))
    q[leg] = angles
    return legs_fk(robot, q)[leg]


# --------------------------------------------------------------------------- inverse

class _Consts(object):
    """Per-robot constants as Python floats: the per-tick IK runs on plain floats
    (about 7x faster than numpy on (6,)-sized arrays, which matters on a Jetson)."""

    __slots__ = ("geometry", "limits", "hips", "cs", "l1", "l2", "l3", "lim", "d_min", "d_max",
                 "bounds", "reach", "knee_num", "knee_den", "l2sq", "l3sq", "two_l2")

    def __init__(self, robot):
        g = robot.geometry
        self.geometry, self.limits = g, robot.joint_limits
        self.hips = [tuple(float(v) for v in leg.hip) for leg in g.legs]
        self.cs = [(math.cos(leg.yaw), math.sin(leg.yaw)) for leg in g.legs]
        self.l1, self.l2, self.l3 = float(g.coxa), float(g.femur), float(g.tibia)
        self.lim = [tuple(float(v) for v in row) for row in robot.joint_limits]
        self.d_min, self.d_max = abs(self.l2 - self.l3), self.l2 + self.l3
        # the same numbers _solve_leg would compute from the above on every call
        self.bounds = [(lo - _LIMIT_TOL, hi + _LIMIT_TOL) for lo, hi in self.lim]
        self.reach = (self.d_min - _REACH_TOL, self.d_max + _REACH_TOL)
        l2, l3 = self.l2, self.l3
        self.knee_num, self.knee_den = l2 * l2 + l3 * l3, 2.0 * l2 * l3
        self.l2sq, self.l3sq, self.two_l2 = l2 * l2, l3 * l3, 2.0 * l2


#: id(geometry) -> _Consts. Keyed by the (immutable) geometry and joint-limit objects,
#: which configs derived from one another share (``RobotConfig.with_arm`` etc.): one
#: entry per loaded robot, not one per derived config.
_CONSTS: Dict[int, "_Consts"] = {}


def _consts(robot) -> _Consts:
    c = _CONSTS.get(id(robot.geometry))
    if c is None or c.geometry is not robot.geometry or c.limits is not robot.joint_limits:
        c = _CONSTS[id(robot.geometry)] = _Consts(robot)
    return c


def _solve_leg(k: _Consts, i: int, fx: float, fy: float, fz: float):
    """IK of one leg on floats: ((qc, qf, qt), reachable, in_limits).

    Unreachable targets are projected onto the reachable band along their ray
    from the femur axis; the returned angles are not yet clamped to limits.
    """
    hx, hy, hz = k.hips[i]
    c, s = k.cs[i]
    dx, dy = fx - hx, fy - hy
    lx = c * dx + s * dy                      # foot in the leg frame (eq. 6)
    ly = -s * dx + c * dy
    lz = fz - hz
    (c_lo, c_hi), (f_lo, f_hi), (t_lo, t_hi) = k.bounds     # the limits +- _LIMIT_TOL
    psi = math.atan2(ly, lx)                  # eq. 4-5: coxa azimuth
    r = math.hypot(lx, ly) - k.l1
    if not c_lo <= psi <= c_hi:
        # Foot tucked in behind the coxa axis: the other azimuth, negative reach.
        flip = math.atan2(-ly, -lx)
        if c_lo <= flip <= c_hi:
            psi, r = flip, -math.hypot(lx, ly) - k.l1
    dist = math.hypot(r, lz)
    reach_lo, reach_hi = k.reach              # d_min, d_max +- _REACH_TOL
    reachable = reach_lo <= dist <= reach_hi
    if not reachable:
        d_safe = min(max(dist, k.d_min + 1e-9), k.d_max - 1e-9)
        if dist > 0.0:
            r, lz = r * d_safe / dist, lz * d_safe / dist
        else:
            r = d_safe
        dist = d_safe
    # eq. 8-9: law of cosines in the leg plane, knee-up branch
    # (l2^2 + l3^2 - d^2) / (2 l2 l3) and (l2^2 + d^2 - l3^2) / (2 l2 d), constants from k
    cos_knee = (k.knee_num - dist * dist) / k.knee_den
    knee = math.acos(min(1.0, max(-1.0, cos_knee)))           # interior angle at the knee
    cos_a = (k.l2sq + dist * dist - k.l3sq) / (k.two_l2 * max(dist, 1e-12))
    phi_f = math.atan2(lz, r) + math.acos(min(1.0, max(-1.0, cos_a)))   # femur elevation
    qf = (-phi_f + math.pi) % _TWO_PI - math.pi
    qt = knee - HALF_PI
    ok = (reachable and c_lo <= psi <= c_hi and f_lo <= qf <= f_hi and t_lo <= qt <= t_hi)
    return (psi, qf, qt), reachable, ok


def legs_ik(robot, feet: np.ndarray) -> IKResult:
    """All-legs IK for the control loop: never raises on a bad pose, never returns NaN.

    feet -- (6, 3) foot targets in {c}, m. See ``IKResult`` for the flags; the
    supervisor decides what an unreachable or limited leg means. Raises
    ``ValueError`` only for malformed input (wrong shape, NaN/inf).
    """
    feet = np.asarray(feet, float)
    if feet.shape != (6, 3):
        raise ValueError("feet must have shape (6, 3), got %s" % (feet.shape,))
    rows = feet.tolist()
    if not all(math.isfinite(v) for row in rows for v in row):
        raise ValueError("feet targets must be finite, got %s" % (feet,))
    k = _consts(robot)
    (c_lo, c_hi), (f_lo, f_hi), (t_lo, t_hi) = k.lim
    angles, reachable, in_limits = [], [], []
    for i, (fx, fy, fz) in enumerate(rows):
        (qc, qf, qt), reach, ok = _solve_leg(k, i, fx, fy, fz)
        angles.append((min(max(qc, c_lo), c_hi), min(max(qf, f_lo), f_hi),   # clamped
                       min(max(qt, t_lo), t_hi)))
        reachable.append(reach)
        in_limits.append(ok)
    return IKResult(angles=np.array(angles), reachable=np.array(reachable),
                    in_limits=np.array(in_limits))


def leg_ik(robot, leg: int, foot: Sequence[float]) -> np.ndarray:
    """Joint angles (coxa, femur, tibia) rad placing ``leg``'s foot at ``foot`` ({c}, m).

    Raises ``UnreachableError`` or ``JointLimitError`` (both ``IKError``).
    """
    f = np.asarray(foot, float)
    if f.shape != (3,) or not np.all(np.isfinite(f)):
        raise ValueError("foot must be a finite (3,) position, got %r" % (f,))
    if not 0 <= leg < 6:
        raise ValueError("leg must be 0..5, got %r" % (leg,))
    q, reachable, ok = _solve_leg(_consts(robot), leg, float(f[0]), float(f[1]), float(f[2]))
    if not reachable:
        g = robot.geometry
        raise UnreachableError(leg, f, "out of reach (femur+tibia span %.1f-%.1f mm)"
                               % (abs(g.femur - g.tibia) * 1e3, (g.femur + g.tibia) * 1e3))
    if not ok:
        names = ("coxa", "femur", "tibia")
        lim = robot.joint_limits
        bad = [("%s %.1f deg not in [%.0f, %.0f]" % (names[j], math.degrees(q[j]),
                                                     math.degrees(lim[j, 0]),
                                                     math.degrees(lim[j, 1])))
               for j in range(3)
               if not lim[j, 0] - _LIMIT_TOL <= q[j] <= lim[j, 1] + _LIMIT_TOL]
        raise JointLimitError(leg, f, "joint limit: " + "; ".join(bad))
    return np.array(q)


# --------------------------------------------------------------------------- body pose

def body_pose_feet(feet: Vector, translation: Vector = (0.0, 0.0, 0.0),
                   rx: float = 0.0, ry: float = 0.0, rz: float = 0.0,
                   pivot: Optional[Vector] = None) -> np.ndarray:
    """Feet in the body frame after moving the body, feet fixed on the ground.

    feet        -- (N, 3) foot positions in the *nominal* body frame (the body
                   frame before the pose change), m
    translation -- body displacement, m, in the nominal frame
    rx, ry, rz  -- body rotation (eq. 10 order), rad, about ``pivot``
    pivot       -- point the body rotates about, nominal frame (default: the
                   body origin). A pivot on the ground under the body shifts
                   the CoG as well as tilting it.

    Returns R^T (feet - pivot - translation) + pivot, i.e. where the feet are
    in the new body frame.
    """
    feet = np.asarray(feet, float)
    r = rotation_xyz(rx, ry, rz)
    p = np.zeros(3) if pivot is None else np.asarray(pivot, float)
    t = np.asarray(translation, float)
    return (feet - p - t) @ r + p   # row-vector form of R^T (x)


def body_ik(robot, feet: Vector, translation: Vector = (0.0, 0.0, 0.0),
            rx: float = 0.0, ry: float = 0.0, rz: float = 0.0,
            pivot: Optional[Vector] = None) -> IKResult:
    """Joint angles holding ``feet`` (nominal body frame) while the body takes a pose."""
    return legs_ik(robot, body_pose_feet(feet, translation, rx, ry, rz, pivot))


# --------------------------------------------------------------------------- helpers

def standing_joint_angles(robot) -> np.ndarray:
    """(6, 3) standing pose for every leg, rad."""
    return np.tile(np.asarray(robot.standing_pose, float), (6, 1))


def standing_feet(robot) -> np.ndarray:
    """(6, 3) foot positions of the standing pose in {c}, m."""
    return legs_fk(robot, standing_joint_angles(robot))


def check_standing_pose(robot) -> Optional[str]:
    """A config problem message if the standing pose is not a usable stance, else None."""
    feet = standing_feet(robot)
    if np.any(feet[:, 2] >= 0):
        return ("standing_pose_deg: feet are not below the body (foot heights %s mm)"
                % np.round(feet[:, 2] * 1e3, 1).tolist())
    res = legs_ik(robot, feet)
    if not res.all_ok:
        return "standing_pose_deg: the standing feet cannot be reached by inverse kinematics"
    return None
