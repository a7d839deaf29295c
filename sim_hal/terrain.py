r"""Named, parameterised roof scenes for the simulator.

World frame: **x right, y forward, z up**. The robot starts at ``Terrain.start``
= (x, y, yaw) facing +y (yaw 0) and walks towards the goal line
``y = Terrain.goal_y``. Roofs rise along +y (the ascending walk of the paper's
Test 1).

Every scene is a *profile along y* made of planar segments (each one MuJoCo
box, top face = walking surface, width along x), optionally plus bumps. The
same segment list produces both the MuJoCo geometry and ``Terrain.height``,
so the tests can check one against the other (ray casts) and against the
specification.

How the paper's words were turned into geometry (the paper gives no drawing;
these are our choices, all parameters of ``make_terrain``):

* ``pitch-N/12`` / ``pitch-<A>deg``: a single plane of slope N/12 (angle
  atan(N/12)) or A degrees on a **3.0 m (along the slope, walking direction) x
  2.0 m (across)** platform, mu = 0.8 (paper Test 1: "3.0 m x 2.0 m platform",
  "ascending trials covering 3.0 m"). The low edge is the world origin line
  (y = 0, z = 0); a floor lies ``eave`` m (default 1.0 m) below it, so walking
  off an edge is a real fall. The robot starts on the roof plane, body parallel
  to it, ``margin`` (0.45 m) up the slope from the low edge; the goal line is
  ``margin`` below the top edge (2.1 m of travel along the slope: a body
  0.465 m long cannot cover the full 3.0 m and stay on the platform).
* ``ridge`` (paper: "30 deg angular transition"): a **convex** crease across
  the walking direction where the surface direction changes by ``angle``
  (30 deg) -- i.e. the two roof planes meet at a dihedral of 180 - 30 =
  150 deg. Symmetric by default: the approach rises at ``angle/2`` (15 deg),
  the exit descends at ``angle/2``; ``rise`` (default angle/2) sets the
  approach slope and the exit slope is ``rise - angle``. The phrase has more than
  one fair reading; each is a named scene (``RIDGE_READINGS``): ``ridge`` +15 / -15,
  ``ridge-0/-30`` (a level roof, then 30 deg down), ``ridge-30/0`` (up 30 deg to a
  level top) and ``ridge-30/-30`` (the ridge of a 30 deg roof: a 60 deg change).
* ``valley`` (paper: "135 deg"): a **concave** crease whose dihedral (the
  angle between the two surfaces, measured through the air) is ``angle`` =
  135 deg, i.e. the surface direction changes by 180 - 135 = 45 deg.
  Symmetric by default: the approach descends at 22.5 deg into the valley
  line, the exit rises at 22.5 deg. (Read as a *change* of 135 deg the scene
  would be a near-vertical wall, which no roof has.) A thin horizontal filler
  box closes the V gap the two box ends leave under the crease.
* ``valley-corner``: a real valley -- two roof faces of equal pitch whose eaves meet
  at a ``corner`` (90 deg: an L-shaped house) in plan, so the valley line runs
  diagonally between them -- with a ``dihedral`` (135 deg) between the faces measured
  perpendicular to the valley line (which fixes their pitch: 32.8 deg for 90 / 135),
  crossed at ``cross`` (60 deg) to the valley line in plan. Each face is a plane
  (``PlanesTerrain``: the surface is the higher of the two, one rotated box each); the
  robot starts on the first face with its body normal to it, heading +y, so it starts
  with both a pitch and a roll. The straight ``valley`` profile cannot represent this.
* ``flashing`` (paper: "10 mm elevation change"): a **step up** of ``height``
  (10 mm) with a vertical face across the walking direction, on a plane of
  ``pitch`` (default 0: the flashing test is about the step, not the slope).
  A negative ``height`` is a **step down** (-5..-30 mm in the sweep). On a pitch
  the riser is perpendicular to the roof (each side is one box parallel to it), so
  a step down on a rising roof (and a step up on a falling one) shows its riser
  from above as a steep ramp ``|height| tan(pitch)`` long; ``Terrain.height``
  includes it (``Terrain.risers``).
* Pitched creases: ``rise`` (deg) sets the approach face of ``ridge`` and
  ``valley``; the sweep (``sweep_scene``) uses ``rise`` = 18.43 deg (4/12, walking
  up to the ridge) for a ridge and ``rise`` = -18.43 deg (walking down a 4/12
  face into the valley) for a valley, and ``pitch`` = 18.43 deg for a step.
* Oblique crossing: ``yaw`` (deg, default 0) on ``ridge*``, ``valley`` and
  ``flashing`` turns the robot's start heading, so it walks diagonally and the
  crease / step (which stays along x) lies at ``90 - yaw`` deg to the walking
  direction (``yaw`` 45: the crease at 45 deg), measured in the approach face (the
  robot is yawed in that face; in plan the walk is ``atan(tan(yaw) / cos(pitch))``
  off +y: 46.5 deg on a 4/12 approach). The geometry is unchanged, so the
  start and goal lines are the same values of y and the crossing time is still
  measured between them (the walk between them is ``1 / cos(yaw)`` longer: 1.13 m
  for 0.8 m at 45 deg); the start is moved across to ``x = tan(yaw) d / 2`` (d =
  start-to-goal distance in y; over the approach's pitch) so the walk is centred on the 2.0 m wide
  platform (at 45 deg: from x = +0.4 to -0.4 m, the feet stay > 0.3 m from the
  side edges). Rotating the geometry instead would have needed a new kind of
  terrain (no longer a profile along y) for no gain in what the legs meet.
* For the transitions the crease / step lies at y = ``approach`` (0.4 m)
  after the start line and the goal line is ``exit`` (0.4 m) after it, so the
  crossing time is measured between fixed start and goal lines (paper Test 2;
  its crossing times of 5.7-8.6 s at ~0.1 m/s mean about 0.6-0.9 m). With the
  legs reaching ~0.26 m fore and aft, the robot starts entirely on the
  approach surface and ends entirely on the exit surface. There is
  ``margin`` of platform before the start and after the goal.
* ``rough``: a pitched roof (default 4/12) with ``count`` seeded random
  rectangular bumps (shingle tabs, patches), ``min_height``..``max_height``
  thick (5-20 mm) and ``min_size``..``max_size`` (40-150 mm) square, placed
  between the start and goal lines but never under the starting stance. Bumps
  are boxes parallel to the roof; ``height`` returns the top face of the
  highest bump over a point (vertical walls; the face is offset by
  thickness / cos(pitch) vertically).
* ``flat``: an infinite floor at z = 0, start at the origin, goal 2.0 m ahead.

Heights along y are horizontal coordinates (the start and goal lines are
values of y), not distances along the slope.
"""
import math
import re
from dataclasses import dataclass, field
from typing import Any, Callable, Dict, List, Optional, Tuple

import numpy as np

#: the fair readings of the paper's "30 deg angular transition" (ridge): name ->
#: (change of direction deg, approach slope deg); the exit slope is approach - change
RIDGE_READINGS = {
    "ridge": (30.0, 15.0),            # +15 / -15: symmetric about the crease (the default)
    "ridge-0/-30": (30.0, 0.0),       # a level roof, then 30 deg down
    "ridge-30/0": (30.0, 30.0),       # up 30 deg to a level top
    "ridge-30/-30": (60.0, 30.0),     # a 30 deg roof's ridge: up 30, down 30 (60 deg change)
}
TERRAIN_NAMES = ("flat", "pitch-2/12", "pitch-4/12", "pitch-6/12", "pitch-20deg",
                 "ridge", "ridge-0/-30", "ridge-30/0", "ridge-30/-30", "valley",
                 "valley-corner", "flashing", "rough")

DEFAULT_FRICTION = 0.8          # paper Test 1: mu = 0.8 roofing material
ROOF_RGBA = (0.55, 0.35, 0.28, 1.0)
BUMP_RGBA = (0.35, 0.33, 0.32, 1.0)


@dataclass(frozen=True)
class Segment:
    """A planar strip of surface z = z0 + tan(angle) (y - y0) for y0 <= y < y1."""

    y0: float
    y1: float
    z0: float
    angle: float             # rad, + rises along +y

    def z(self, y: np.ndarray) -> np.ndarray:
        return self.z0 + math.tan(self.angle) * (y - self.y0)


@dataclass(frozen=True)
class Box:
    """A static box geom: centre, half sizes, rotation about world x (rad)."""

    name: str
    pos: Tuple[float, float, float]
    half: Tuple[float, float, float]
    angle_x: float
    rgba: Tuple[float, float, float, float] = ROOF_RGBA
    quat: Optional[Tuple[float, float, float, float]] = None   # (w x y z); overrides angle_x


@dataclass
class Terrain:
    """A scene: geometry for MuJoCo plus the analytic surface height."""

    name: str
    params: Dict[str, Any]
    # x, y, yaw (rad): the surface point the robot stands over (the body sits
    # on the surface normal through it, parallel to the surface) and its heading
    start: Tuple[float, float, float]
    goal_y: float
    friction: float
    x_range: Tuple[float, float]             # platform extent across (inf for flat)
    segments: List[Segment]
    floor_z: float
    boxes: List[Box] = field(default_factory=list)
    bumps: List[Tuple[Box, int, float]] = field(default_factory=list)  # (box, segment, top dz)
    infinite_floor: bool = False
    # risers of a step seen from above (module doc): (y, z of the top edge, roof
    # angle rad, box thickness m); the face runs down perpendicular to the roof
    risers: List[Tuple[float, float, float, float]] = field(default_factory=list)

    # ------------------------------------------------------------------ surface
    @property
    def y_range(self) -> Tuple[float, float]:
        return (self.segments[0].y0, self.segments[-1].y1) if self.segments else \
            (-math.inf, math.inf)

    def _on_platform(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        y0, y1 = self.y_range
        return (x >= self.x_range[0]) & (x <= self.x_range[1]) & (y >= y0) & (y <= y1)

    def height(self, x: Any, y: Any) -> np.ndarray:
        """Surface z (m) under world points (vectorised; floor outside the platform)."""
        x = np.asarray(x, float)
        y = np.asarray(y, float)
        x, y = np.broadcast_arrays(x, y)
        z = np.full(x.shape, self.floor_z, float)
        if not self.segments:
            return z
        on = self._on_platform(x, y)
        for k, s in enumerate(self.segments):
            last = k == len(self.segments) - 1
            m = on & (y >= s.y0) & ((y <= s.y1) if last else (y < s.y1))
            z = np.where(m, s.z(y), z)
        for box, k, dz in self.bumps:
            s = self.segments[k]
            ca, sa = math.cos(s.angle), math.sin(s.angle)
            # bump footprint in roof coordinates (u along the slope from its centre)
            top_y = box.pos[1] - sa * box.half[2]
            u = (y - top_y) / ca
            m = on & (np.abs(x - box.pos[0]) <= box.half[0]) & (np.abs(u) <= box.half[1])
            z = np.where(m, np.maximum(z, s.z(y) + dz), z)
        for y_e, z_e, a, thick in self.risers:
            ca, sa = math.cos(a), math.sin(a)
            lo, hi = sorted((y_e, y_e + sa * thick))
            m = on & (y >= lo) & (y <= hi)
            z = np.where(m, np.maximum(z, z_e - (y - y_e) * ca / sa), z)
        return z

    def slope_angle(self, y: float) -> float:
        """Pitch of the surface at horizontal y (rad, + rising along +y)."""
        for s in self.segments:
            if s.y0 <= y < s.y1:
                return s.angle
        return 0.0

    def normal(self, x: float, y: float) -> np.ndarray:
        a = self.slope_angle(y) if self._on_platform(np.asarray(x), np.asarray(y)) else 0.0
        return np.array([0.0, -math.sin(a), math.cos(a)])

    def start_rotation(self) -> np.ndarray:
        """(3, 3) body -> world of the robot at the start: z along the surface normal,
        heading ``start[2]`` (yaw), parallel to the surface."""
        a = self.slope_angle(self.start[1])
        ca, sa = math.cos(a), math.sin(a)
        c, s = math.cos(self.start[2]), math.sin(self.start[2])
        rx = np.array([[1, 0, 0], [0, ca, -sa], [0, sa, ca]])
        rz = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
        return rx @ rz

    def describe(self) -> str:
        return "%s %s" % (self.name, ", ".join("%s=%s" % kv for kv in sorted(self.params.items())))


@dataclass
class PlanesTerrain(Terrain):
    """A surface that is the highest of several planes over a rectangular platform (a
    concave corner of two roof faces: ``valley-corner``). ``planes``: (point, unit
    normal) each; ``segments`` is one level strip spanning the platform (for its extent
    only; heights, slopes and normals come from the planes)."""

    planes: List[Tuple[np.ndarray, np.ndarray]] = field(default_factory=list)

    def _plane_z(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        zs = [p[2] - (n[0] * (x - p[0]) + n[1] * (y - p[1])) / n[2] for p, n in self.planes]
        return np.max(np.stack(zs), axis=0)

    def height(self, x: Any, y: Any) -> np.ndarray:
        x = np.asarray(x, float)
        y = np.asarray(y, float)
        x, y = np.broadcast_arrays(x, y)
        return np.where(self._on_platform(x, y), self._plane_z(x, y), self.floor_z)

    def _face(self, x: float, y: float) -> int:
        zs = [p[2] - (n[0] * (x - p[0]) + n[1] * (y - p[1])) / n[2] for p, n in self.planes]
        return int(np.argmax(zs))

    def normal(self, x: float, y: float) -> np.ndarray:
        if not self._on_platform(np.asarray(x), np.asarray(y)):
            return np.array([0.0, 0.0, 1.0])
        return self.planes[self._face(x, y)][1].copy()

    def slope_angle(self, y: float) -> float:
        """Pitch along +y of the face under (start x, y), rad."""
        n = self.normal(self.start[0], y)
        return math.atan2(-n[1], n[2])

    def start_rotation(self) -> np.ndarray:
        n = self.normal(self.start[0], self.start[1])
        c, s = math.cos(self.start[2]), math.sin(self.start[2])
        heading = np.array([-s, c, 0.0])               # yaw 0 faces +y
        yb = heading - (heading @ n) * n
        yb /= np.linalg.norm(yb)
        xb = np.cross(yb, n)
        return np.column_stack([xb, yb, n])


# ---------------------------------------------------------------------- builders

def _segment_boxes(segments: List[Segment], x_range: Tuple[float, float],
                   thickness: float) -> List[Box]:
    boxes = []
    xc, hx = 0.5 * (x_range[0] + x_range[1]), 0.5 * (x_range[1] - x_range[0])
    for k, s in enumerate(segments):
        ca, sa = math.cos(s.angle), math.sin(s.angle)
        ym = 0.5 * (s.y0 + s.y1)
        zm = float(s.z(np.array(ym)))
        hl = 0.5 * (s.y1 - s.y0) / ca               # half length along the slope
        n = (0.0, -sa, ca)                          # top-face normal
        pos = (xc, ym - n[1] * thickness / 2, zm - n[2] * thickness / 2)
        boxes.append(Box("roof%d" % k, pos, (hx, hl, thickness / 2), s.angle))
    return boxes


def _pitch(name: str, angle: float, length: float = 3.0, width: float = 2.0,
           margin: float = 0.45, eave: float = 1.0, friction: float = DEFAULT_FRICTION,
           thickness: float = 0.05) -> Terrain:
    if not 0.0 <= angle < math.radians(60):
        raise ValueError("terrain %s: pitch angle %.1f deg outside [0, 60)"
                         % (name, math.degrees(angle)))
    if not 0 < 2 * margin < length:
        raise ValueError("terrain %s: margin %.2f m does not fit a %.2f m roof" % (name, margin, length))
    ca = math.cos(angle)
    seg = [Segment(0.0, length * ca, 0.0, angle)]
    x_range = (-width / 2, width / 2)
    return Terrain(name=name, params=dict(angle_deg=round(math.degrees(angle), 4), length=length,
                                          width=width, margin=margin, eave=eave,
                                          friction=friction),
                   start=(0.0, margin * ca, 0.0), goal_y=(length - margin) * ca,
                   friction=friction, x_range=x_range, segments=seg, floor_z=-eave,
                   boxes=_segment_boxes(seg, x_range, thickness))


def _crease(name: str, a0: float, a1: float, approach: float, exit: float, margin: float,
            width: float, eave: float, friction: float, thickness: float,
            step: float = 0.0, params: Optional[Dict[str, Any]] = None,
            yaw: float = 0.0) -> Terrain:
    """Two planes meeting at y = y_t (slopes a0 then a1), optional step of ``step`` at y_t;
    ``yaw`` (deg): the start heading (oblique crossing, module doc)."""
    if not -60.0 <= yaw <= 60.0:
        raise ValueError("terrain %s: yaw must be in [-60, 60] deg, got %g" % (name, yaw))
    # heading in plan: the body is yawed in the approach face, then tilted with it
    x0 = math.tan(math.radians(yaw)) / math.cos(a0) * (approach + exit) / 2
    if abs(x0) + 0.35 > width / 2:
        raise ValueError("terrain %s: a %g deg walk leaves the %.1f m wide platform"
                         % (name, yaw, width))
    y_s = margin
    y_t = y_s + approach
    y_g = y_t + exit
    y_end = y_g + margin
    z_t = math.tan(a0) * (y_t - 0.0)
    segs = [Segment(0.0, y_t, 0.0, a0), Segment(y_t, y_end, z_t + step, a1)]
    x_range = (-width / 2, width / 2)
    boxes = _segment_boxes(segs, x_range, thickness)
    if a1 > a0:   # concave crease: fill the V gap under it, below both faces (a crease
        # in a falling roof: the exit face falls too)
        top = z_t + min(0.0, -0.05 * math.tan(a0), 0.05 * math.tan(a1))
        boxes.append(Box("crease_fill", (0.0, y_t, top - thickness / 2),
                         (width / 2, 0.05, thickness / 2), 0.0))
    risers = []
    if step < 0 and math.sin(a0) > 0:        # the upper box's end face, seen from above
        risers.append((y_t, z_t, a0, thickness))
    elif step > 0 and math.sin(a1) < 0:      # the upper box's start face
        risers.append((y_t, z_t + step, a1, thickness))
    return Terrain(name=name, params=params or {}, start=(x0, y_s, math.radians(yaw)),
                   goal_y=y_g, friction=friction, x_range=x_range, segments=segs,
                   floor_z=-eave, boxes=boxes, risers=risers)


def _quat_from_matrix(r: np.ndarray) -> Tuple[float, float, float, float]:
    w = math.sqrt(max(0.0, 1.0 + r[0, 0] + r[1, 1] + r[2, 2])) / 2
    if w > 1e-6:
        return (w, (r[2, 1] - r[1, 2]) / (4 * w), (r[0, 2] - r[2, 0]) / (4 * w),
                (r[1, 0] - r[0, 1]) / (4 * w))
    i = int(np.argmax(np.diag(r)))
    j, k = (i + 1) % 3, (i + 2) % 3
    v = math.sqrt(max(0.0, 1.0 + r[i, i] - r[j, j] - r[k, k])) / 2
    q = [0.0, 0.0, 0.0, 0.0]
    q[0] = (r[k, j] - r[j, k]) / (4 * v)
    q[1 + i] = v
    q[1 + j] = (r[j, i] + r[i, j]) / (4 * v)
    q[1 + k] = (r[k, i] + r[i, k]) / (4 * v)
    return (q[0], q[1], q[2], q[3])


def _valley_corner(name: str, dihedral: float, corner: float, cross: float, approach: float,
                   exit: float, margin: float, width: float, eave: float, friction: float,
                   thickness: float) -> Terrain:
    """Two roof faces of equal pitch meeting at a valley line; their eaves meet at
    ``corner`` deg in plan (90: an L-shaped house); the dihedral between the faces,
    measured through the air perpendicular to the valley line, is ``dihedral`` deg; the
    walk (+y) crosses the valley line at ``cross`` deg in plan (90: square on)."""
    if not 90 < dihedral < 180 or not 30 <= corner <= 150 or not 20 <= cross <= 90:
        raise ValueError("terrain valley-corner: need 90 < dihedral < 180, 30 <= corner <= "
                         "150, 20 <= cross <= 90 deg")
    y_s = margin
    y_t = y_s + approach
    y_g = y_t + exit
    length = y_g + margin
    # valley line through (0, y_t) at ``cross`` deg to the walking direction, in plan
    c = math.radians(cross)
    v = np.array([math.sin(c), math.cos(c)])          # along the line (cross 90: along +x)
    nv = np.array([v[1], -v[0]])                      # in-plan normal toward the start side
    h = math.radians(corner) / 2                      # each face's gradient h off the line
    g_a = math.cos(h) * v + math.sin(h) * nv          # uphill in plan, start face
    g_b = math.cos(h) * v - math.sin(h) * nv
    # pitch t of both faces from the dihedral between their upward normals:
    # cos(180 - dihedral) = (tan^2 t g_a.g_b + 1) / (1 + tan^2 t)
    k = math.cos(math.radians(180.0 - dihedral))
    gg = float(g_a @ g_b)
    if not k > gg:
        raise ValueError("terrain valley-corner: no pitch gives that dihedral for that corner")
    tan_t = math.sqrt((1.0 - k) / (k - gg))
    if math.atan(tan_t) >= math.radians(50):
        raise ValueError("terrain valley-corner: faces of %.1f deg are too steep"
                         % math.degrees(math.atan(tan_t)))
    # start point on the start face at height 0: z = tan_t g . (p - p0) on each face
    p_t = np.array([0.0, y_t])
    z_t = -tan_t * float(g_a @ (np.array([0.0, y_s]) - p_t))     # the line's height at y_t
    planes = []
    boxes = []
    for i, g in enumerate((g_a, g_b)):
        nrm = np.array([-tan_t * g[0], -tan_t * g[1], 1.0])
        nrm /= np.linalg.norm(nrm)
        point = np.array([p_t[0], p_t[1], z_t])
        planes.append((point, nrm))
        # a box whose top face lies in the plane, centred over the platform centre
        xc, yc = 0.0, length / 2
        zc = z_t + tan_t * float(g @ (np.array([xc, yc]) - p_t))
        yb = np.array([0.0, 1.0, 0.0]) - nrm[1] * nrm
        yb /= np.linalg.norm(yb)
        xb = np.cross(yb, nrm)
        rot = np.column_stack([xb, yb, nrm])
        centre = np.array([xc, yc, zc]) - nrm * thickness / 2
        # long enough that the face covers the platform footprint from any tilt
        boxes.append(Box("face%d" % i, tuple(centre), (width, length, thickness / 2), 0.0,
                         quat=_quat_from_matrix(rot)))
    seg = [Segment(0.0, length, 0.0, 0.0)]
    t = PlanesTerrain(name=name, params=dict(dihedral=dihedral, corner=corner, cross=cross,
                                             approach=approach, exit=exit, margin=margin,
                                             width=width, eave=eave, friction=friction,
                                             pitch_deg=round(math.degrees(math.atan(tan_t)), 3)),
                      start=(0.0, y_s, 0.0), goal_y=y_g, friction=friction,
                      x_range=(-width / 2, width / 2), segments=seg,
                      floor_z=float(min(0.0, z_t)) - eave, boxes=boxes, planes=planes)
    return t


def _rough(name: str, pitch_deg: float, seed: int, count: int, min_height: float,
           max_height: float, min_size: float, max_size: float, **kw: Any) -> Terrain:
    if not 0 <= min_height <= max_height or not 0 < min_size <= max_size:
        raise ValueError("terrain rough: need 0 <= min_height <= max_height and "
                         "0 < min_size <= max_size")
    for key, value in (("seed", seed), ("count", count)):
        if isinstance(value, bool) or int(value) != value:
            raise ValueError("terrain rough: %s must be a whole number, got %r" % (key, value))
    seed, count = int(seed), int(count)
    t = _pitch(name, math.radians(pitch_deg), **kw)
    t.params.update(pitch_deg=pitch_deg, seed=seed, count=count, min_height=min_height,
                    max_height=max_height, min_size=min_size, max_size=max_size)
    rng = np.random.default_rng(seed)
    s = t.segments[0]
    ca, sa = math.cos(s.angle), math.sin(s.angle)
    u_start = t.start[1] / ca
    u_goal = t.goal_y / ca
    keep_out = 0.32                        # stance half-length + a bump: start is clean
    for i in range(count):
        h = float(rng.uniform(min_height, max_height))
        sx = float(rng.uniform(min_size, max_size))
        sy = float(rng.uniform(min_size, max_size))
        x = float(rng.uniform(t.x_range[0] + 0.1, t.x_range[1] - 0.1))
        u = float(rng.uniform(u_start + keep_out, u_goal))
        # box parallel to the roof, bottom face on the roof plane
        yc = u * ca
        zc = s.z(np.array(yc))
        pos = (x, yc - sa * h / 2, float(zc) + ca * h / 2)
        box = Box("bump%d" % i, pos, (sx / 2, sy / 2, h / 2), s.angle, BUMP_RGBA)
        t.bumps.append((box, 0, h / ca))
    return t


def _parse_pitch(name: str) -> Optional[float]:
    m = re.fullmatch(r"pitch-(\d+(?:\.\d+)?)/12", name)
    if m:
        return math.atan(float(m.group(1)) / 12.0)
    m = re.fullmatch(r"pitch-(\d+(?:\.\d+)?)deg", name)
    if m:
        return math.radians(float(m.group(1)))
    return None


def make_terrain(name: str, **params: Any) -> Terrain:
    """Build a named scene; keyword parameters override the defaults (see module doc)."""
    if not isinstance(name, str):
        raise TypeError("terrain name must be a string, got %r" % (name,))
    common = dict(width=2.0, eave=1.0, friction=DEFAULT_FRICTION, thickness=0.05)

    def take(defaults: Dict[str, Any]) -> Dict[str, Any]:
        allowed = dict(common, **defaults)
        bad = sorted(set(params) - set(allowed))
        if bad:
            raise ValueError("terrain %s: unknown parameter(s) %s (allowed: %s)"
                             % (name, ", ".join(bad), ", ".join(sorted(allowed))))
        allowed.update(params)
        return allowed

    if name == "flat":
        p = take(dict(goal=2.0))
        return Terrain(name="flat", params=p, start=(0.0, 0.0, 0.0), goal_y=float(p["goal"]),
                       friction=p["friction"], x_range=(-math.inf, math.inf), segments=[],
                       floor_z=0.0, infinite_floor=True)
    angle = _parse_pitch(name)
    if angle is not None:
        p = take(dict(length=3.0, margin=0.45))
        return _pitch(name, angle, **p)
    if name in RIDGE_READINGS or name == "valley":
        return _ridge_or_valley(name, take)
    if name == "valley-corner":
        p = take(dict(dihedral=135.0, corner=90.0, cross=60.0, approach=0.4, exit=0.4,
                      margin=0.45))
        return _valley_corner(name, **p)
    if name == "flashing":
        p = take(dict(height=0.010, pitch=0.0, approach=0.4, exit=0.4, margin=0.45, yaw=0.0))
        if not 0 < abs(p["height"]) < 0.1 or abs(p["height"]) >= p["thickness"]:
            raise ValueError("terrain flashing: height must be in (-0.1, 0.1) m, not 0 "
                             "(negative: a step down), and smaller than the thickness")
        a = math.radians(p["pitch"])
        return _crease(name, a, a, p["approach"], p["exit"], p["margin"], p["width"],
                       p["eave"], p["friction"], p["thickness"], step=p["height"],
                       params=_shown(p), yaw=p["yaw"])
    if name == "rough":
        p = take(dict(pitch_deg=math.degrees(math.atan(4 / 12)), seed=0, count=40,
                      min_height=0.005, max_height=0.020, min_size=0.04, max_size=0.15,
                      length=3.0, margin=0.45))
        return _rough(name, **p)
    raise ValueError("unknown terrain %r (known: %s, or pitch-N/12, pitch-<A>deg)"
                     % (name, ", ".join(TERRAIN_NAMES)))


def _ridge_or_valley(name: str, take: Callable[[Dict[str, Any]], Dict[str, Any]]) -> Terrain:
    """A crease: a ridge reading (``RIDGE_READINGS``, angle = the transition) or the
    valley (angle = the dihedral)."""
    change0, rise0 = RIDGE_READINGS.get(name, (135.0, None))
    p = take(dict(angle=change0, rise=rise0 if name != "ridge" else None, approach=0.4,
                  exit=0.4, margin=0.45, yaw=0.0))
    if name != "valley":
        change = math.radians(p["angle"])
        if not 0 < change < math.radians(90):
            raise ValueError("terrain ridge: angle (transition) must be in (0, 90) deg")
    else:
        if not 90 < p["angle"] < 180:
            raise ValueError("terrain valley: angle (dihedral) must be in (90, 180) deg")
        change = -math.radians(180.0 - p["angle"])
    a0 = change / 2 if p["rise"] is None else math.radians(p["rise"])
    if name == "valley" and p["rise"] is None:
        a0 = change / 2        # descend into the valley
    a1 = a0 - change
    for a in (a0, a1):
        if abs(a) >= math.radians(60):
            raise ValueError("terrain %s: plane slope %.1f deg too steep"
                             % (name, math.degrees(a)))
    return _crease(name, a0, a1, p["approach"], p["exit"], p["margin"], p["width"],
                   p["eave"], p["friction"], p["thickness"], params=_shown(p),
                   yaw=p["yaw"])


def _shown(p: Dict[str, Any]) -> Dict[str, Any]:
    """The scene's parameters as recorded (``describe``): ``yaw`` only when not 0, so the
    scenes from before it existed describe themselves as they did."""
    return {k: v for k, v in p.items() if k != "yaw" or p["yaw"]}


# ------------------------------------------------------------ the transition family

FAMILY_KINDS = ("ridge", "valley", "step")
#: roof the transition sits on: the approach face's pitch, deg ("level": see family_scene)
FAMILY_ROOFS = {"level": 0.0, "4/12": math.degrees(math.atan(4.0 / 12.0))}
FAMILY_RANGES = {"ridge": (10.0, 45.0), "valley": (135.0, 175.0), "step": (-30.0, 30.0)}


def family_scene(kind: str, value: float, roof: str = "level", yaw: float = 0.0,
                 **extra: Any) -> Terrain:
    """One member of the transition family of the generality sweep (issue 10).

    kind   -- ``ridge`` (``value`` = change of direction, deg, 10..45), ``valley``
              (``value`` = dihedral through the air, deg, 135..175) or ``step``
              (``value`` = height, mm, +-5..30; negative: a step down);
    roof   -- ``level``: the crease symmetric about the horizontal (a ridge rises at
              value/2 and falls at value/2, a valley falls and rises at (180 -
              value)/2; ridge 30 and valley 135 are then exactly the ``ridge`` and
              ``valley`` scenes), a step on a level roof (step +10 is ``flashing``);
              ``4/12``: the approach face is a 4/12 pitch -- rising to a ridge, falling
              into a valley (the way one meets them on a roof; a 4/12 approach *rising*
              into a 135 deg valley would leave a 63 deg exit face), rising over a step;
    yaw    -- start heading, deg (45: the crease at 45 deg to the walking direction).
    ``extra`` goes to ``make_terrain`` (friction, ...).
    """
    if kind not in FAMILY_KINDS:
        raise ValueError("family: kind must be one of %s, got %r" % (", ".join(FAMILY_KINDS),
                                                                     kind))
    if roof not in FAMILY_ROOFS:
        raise ValueError("family: roof must be one of %s, got %r" % (", ".join(FAMILY_ROOFS),
                                                                     roof))
    lo, hi = FAMILY_RANGES[kind]
    value = float(value)
    if not lo <= value <= hi or (kind == "step" and abs(value) < 1.0):
        raise ValueError("family: %s %g outside %g..%g%s" % (
            kind, value, lo, hi, " (and not 0)" if kind == "step" else ""))
    pitch = FAMILY_ROOFS[roof]
    params: Dict[str, Any] = dict(extra)
    if yaw:
        params["yaw"] = float(yaw)
    if kind == "step":
        if pitch:
            params["pitch"] = pitch
        return make_terrain("flashing", height=value / 1000.0, **params)
    if pitch:
        params["rise"] = pitch if kind == "ridge" else -pitch
    return make_terrain(kind, angle=value, **params)
