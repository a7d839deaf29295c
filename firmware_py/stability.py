"""Static stability: support polygon and the McGhee-Frank stability margin.

The support polygon is the convex hull of the stance feet. The CoG and the
feet are rotated from the body frame {c} into a *gravity-aligned* frame whose
yaw follows the body (paper eq. 10 with the yaw removed: ``Ry(ry) Rx(rx)``,
"the global reference frame rotates with the robot's reference frame around
the Z-axis") and projected along gravity by dropping z. The margin
S_m = min distance from the projected CoG to the polygon edges (McGhee & Frank
1968; the paper's min(D1, D2, D3) for a tripod), positive inside.

Outside the polygon the margin is minus the Euclidean distance to the polygon
boundary. With fewer than three stance feet, or feet that do not span an area
(collinear), there is no support polygon and the margin is ``-inf``
(``NO_SUPPORT``): callers that serialise it should map it to a sentinel.

``robot_cog(cfg, q)`` is the whole-robot CoG in {c} from the joint angles: the
body mass at ``mass.cog_offset`` plus each link's mass at its midpoint (the
same mass model as the simulator). The legs are about half the mass of a Muto,
so this CoG moves several mm with the swing legs; use it for the margin when
that precision matters.

Removing the yaw does not change the margin (the xy plane is rotated
rigidly); it fixes the axes for the posture controller, which shares
``gravity_frame_rows``.
"""
import math
from typing import List, Sequence, Tuple

import numpy as np

NO_SUPPORT = float("-inf")
_AREA_EPS = 1e-12   # m^2: hulls thinner than this count as degenerate


def _cross(o, a, b) -> float:
    return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])


def convex_polygon(points_xy) -> np.ndarray:
    """Counter-clockwise convex hull (M, 2) of 2-D points (Andrew's monotone chain).

    Duplicate and collinear points are dropped; fewer than three distinct
    non-collinear points give the M < 3 remaining vertices.
    """
    pts = list(set((float(p[0]), float(p[1])) for p in points_xy))
    return np.array(_hull_list(pts), float).reshape(-1, 2)


def _hull_list(pts: List[Tuple[float, float]]) -> List[Tuple[float, float]]:
    pts = sorted(pts)
    if len(pts) <= 2:
        return pts
    lower: List[Tuple[float, float]] = []
    for p in pts:
        while len(lower) >= 2 and _cross(lower[-2], lower[-1], p) <= 0.0:
            lower.pop()
        lower.append(p)
    upper: List[Tuple[float, float]] = []
    for p in reversed(pts):
        while len(upper) >= 2 and _cross(upper[-2], upper[-1], p) <= 0.0:
            upper.pop()
        upper.append(p)
    return lower[:-1] + upper[:-1]


def _margin_list(px: float, py: float, poly: Sequence[Tuple[float, float]]) -> float:
    n = len(poly)
    if n < 3:
        return NO_SUPPORT
    area2 = 0.0
    for i in range(n):
        ax, ay = poly[i]
        bx, by = poly[(i + 1) % n]
        area2 += ax * by - bx * ay
    if area2 <= 2.0 * _AREA_EPS:
        return NO_SUPPORT
    inside = math.inf
    outside = math.inf
    is_inside = True
    for i in range(n):
        ax, ay = poly[i]
        bx, by = poly[(i + 1) % n]
        ex, ey = bx - ax, by - ay
        length = math.sqrt(ex * ex + ey * ey)
        if length == 0.0:
            continue
        d = (ex * (py - ay) - ey * (px - ax)) / length     # signed, + = left = inside (CCW)
        if d < 0.0:
            is_inside = False
        if d < inside:
            inside = d
        # Euclidean distance to the segment
        t = ((px - ax) * ex + (py - ay) * ey) / (length * length)
        t = 0.0 if t < 0.0 else (1.0 if t > 1.0 else t)
        qx, qy = ax + t * ex - px, ay + t * ey - py
        ds = math.sqrt(qx * qx + qy * qy)
        if ds < outside:
            outside = ds
    return inside if is_inside else -outside


def polygon_margin(point_xy, polygon) -> float:
    """Distance from ``point_xy`` to the nearest edge of a CCW convex ``polygon``.

    Positive inside, negative outside (minus the distance to the boundary),
    ``-inf`` for a polygon with fewer than three vertices or no area.
    """
    poly = [(float(p[0]), float(p[1])) for p in polygon]
    return _margin_list(float(point_xy[0]), float(point_xy[1]), poly)


def _rows(a):
    """An array as Python lists (iterating a (6, 3) array row by row costs 10x more)."""
    return a.tolist() if isinstance(a, np.ndarray) else a


def gravity_frame_rows(rotation) -> Tuple[Tuple[float, float, float], Tuple[float, float, float]]:
    """First two rows of ``Rz(-yaw) R`` (= ``Ry(ry) Rx(rx)``) for a body->world ``rotation``.

    ``(row_x . v, row_y . v)`` is the gravity projection of a body vector ``v``
    in the frame whose z is up and whose y follows the body heading.
    """
    r = _rows(rotation)
    r00, r01, r02 = float(r[0][0]), float(r[0][1]), float(r[0][2])
    r10, r11, r12 = float(r[1][0]), float(r[1][1]), float(r[1][2])
    h = math.sqrt(r00 * r00 + r10 * r10)
    if h < 1e-9:   # body x axis vertical: yaw undefined, keep the matrix as is
        return (r00, r01, r02), (r10, r11, r12)
    c, s = r00 / h, r10 / h
    return ((c * r00 + s * r10, c * r01 + s * r11, c * r02 + s * r12),
            (-s * r00 + c * r10, -s * r01 + c * r11, -s * r02 + c * r12))


def project_points(points_body, rotation) -> np.ndarray:
    """(N, 2) gravity projection of (N, 3) body-frame points (yaw removed)."""
    rx_, ry_ = gravity_frame_rows(rotation)
    pts = np.asarray(points_body, float).reshape(-1, 3)
    m = np.array([rx_, ry_]).T
    return pts @ m


def stability_margin(feet_body, stance, rotation, cog_body=(0.0, 0.0, 0.0)) -> float:
    """McGhee-Frank margin, m, of the CoG over the stance feet, along gravity.

    feet_body -- (6, 3) feet in {c}, m; stance -- (6,) bool, foot carries load;
    rotation  -- (3, 3) body->world (e.g. ``attitude.rotation``);
    cog_body  -- (3,) CoG in {c}, m.
    Returns the margin (negative outside, ``NO_SUPPORT`` = -inf with < 3 feet).
    """
    (a0, a1, a2), (b0, b1, b2) = gravity_frame_rows(rotation)
    pts = []
    for f, on in zip(_rows(feet_body), _rows(stance)):
        if on:
            fx, fy, fz = float(f[0]), float(f[1]), float(f[2])
            pts.append((a0 * fx + a1 * fy + a2 * fz, b0 * fx + b1 * fy + b2 * fz))
    if len(pts) < 3:
        return NO_SUPPORT
    cx, cy, cz = float(cog_body[0]), float(cog_body[1]), float(cog_body[2])
    px = a0 * cx + a1 * cy + a2 * cz
    py = b0 * cx + b1 * cy + b2 * cz
    return _margin_list(px, py, _hull_list(pts))


def robot_cog(cfg, q) -> np.ndarray:
    """(3,) whole-robot centre of mass in {c}, m, for joint angles ``q`` (6, 3) rad.

    Point masses: body at ``cfg.mass.cog_offset``, coxa / femur / tibia at the
    midpoints of their links (closed-form FK, as ``kinematics.legs_fk``).
    """
    g, m = cfg.geometry, cfg.mass
    q = np.asarray(q, float)
    if q.shape != (6, 3):
        raise ValueError("q must have shape (6, 3), got %s" % (q.shape,))
    l1, l2, l3 = g.coxa, g.femur, g.tibia
    mc, mf, mt = m.coxa, m.femur, m.tibia
    leg_mass = mc + mf + mt
    off = m.cog_offset
    sx, sy, sz = (m.body * float(off[0]), m.body * float(off[1]), m.body * float(off[2]))
    for leg, (qc, qf, qt) in zip(g.legs, q.tolist()):
        phi_t = -qf + qt - 0.5 * math.pi
        cf, sf = math.cos(qf), -math.sin(qf)          # phi_f = -qf
        r_knee = l1 + l2 * cf
        z_knee = l2 * sf
        # mass-weighted radial / vertical sums of the leg, in the leg plane
        r_sum = mc * 0.5 * l1 + mf * (l1 + 0.5 * l2 * cf) + \
            mt * (r_knee + 0.5 * l3 * math.cos(phi_t))
        z_sum = mf * 0.5 * z_knee + mt * (z_knee + 0.5 * l3 * math.sin(phi_t))
        az = leg.yaw + qc
        hip = leg.hip
        sx += leg_mass * float(hip[0]) + r_sum * math.cos(az)
        sy += leg_mass * float(hip[1]) + r_sum * math.sin(az)
        sz += leg_mass * float(hip[2]) + z_sum
    total = m.body + len(g.legs) * leg_mass
    return np.array([sx / total, sy / total, sz / total])
