"""Ground model: the robot's belief of the roof around it (issue 10).

The paper's gait puts every foot on one plane parallel to the body; beyond a
ridge or valley crease that plane is wrong. Touch-down detection
(``touchdown.py``) lets a foot *find* the ground at the end of its swing, but
alone it learns only under that foot, and every foot beyond a crease must
search (slow), or meets the rising face of a valley in mid-swing (stuck). The
ground model keeps what the feet have felt, in a world-fixed frame, so that a
crease found by the front feet tells the middle and rear feet where to land,
and only surprises need a search.

What a roof is, and so the model: **planar facets** (roof faces, the two sides
of a flashing step) meeting at creases (ridges, valleys, hips) and steps.

* **Frame and odometry.** World axes from the attitude estimate (``Estimate.rotation``:
  roll and pitch from gravity, yaw gyro-integrated); the origin is where the model
  started. The body position comes from the stance feet (leg odometry): a foot on the
  ground does not move, so each support foot's world point ("anchor", set when it
  became support) minus its position relative to the body (commanded kinematics,
  rotated into the world) is the body position; the mean over the anchored support
  feet is used. Drift comes only from the attitude error and foot slip, and it does
  not matter much: the model is used within one body length of where it was felt,
  and a foot that lands on known ground within ``facet_tol`` of the prediction pulls the
  robot's height back onto the map (``relocalize_gain``).
* **Evidence** (``GroundModel.add``): world points on the surface with an
  uncertainty. Touch-downs are one kind (``GroundFootholds.observe`` adds the point
  where each foot found the ground); a range sensor would be another -- the
  interface takes any points.
* **Facets.** A point within ``facet_tol`` of a facet's plane joins the nearest such
  facet; otherwise it starts a new one (a crease or a step, felt). A facet's plane is
  the least-squares fit of its points with a weak prior on its slope (the slope of the
  facet the robot stood on when it was found: one or two points do not fix a slope).
  A new point replaces older points of *other* facets within ``replace_radius``
  horizontally (the ground is where it was felt last: a wrong contact -- a switch
  that closed in mid-air -- is overwritten by the next touch-down there, and never
  spreads further than its own facet). Points further than ``forget_distance`` from
  the body, or beyond the ``memory`` newest, are forgotten.
* **Prediction** (``GroundModel.height``): the facet whose points are nearest the
  query, in plan; between two facets (within ``blend_band`` of both) the roof's shape
  decides: if the two planes cross between their point clouds it is a crease, the
  surface is the lower of the two where each facet lies below the other one's plane
  (a convex ridge: ``min``) and the higher where it lies above (a concave valley:
  ``max``); planes that do not cross there are a step, and the nearest facet holds.
  Where nothing has been felt the nearest facet is extrapolated: the ground goes on
  as it was (the touch-down search then handles a surprise).

``GroundFootholds`` is the model as the controller's ``footholds.FootholdSource``:
``heights`` gives the *expected* ground offset of each foot (along the body z axis,
relative to the gait's stance plane) at the point where its swing will end, which
touch-down (``touchdown.update(expect=...)``) flies the swing to; ``observe`` takes
the feet as commanded after touch-down, for odometry and evidence. It needs foot
contact sensors (``touchdown.enabled``): without them every foot lands on the plane
and the model *is* the plane -- the robot as shipped (config check).

Pure logic, numbers in and out; the classes update their own state in place.
"""
import math
from typing import List, Optional, Sequence

import numpy as np

from . import kinematics
from .config import GroundModelConfig
from .footholds import FootholdObservation, FootholdQuery, FootholdSource
from .masks import all_set, any_set, count

_PRIOR_LEVER = 0.1     # m: the slope prior weighs like one point this far from the centroid
_ESTABLISHED = 0.03    # m: a facet whose points spread this much (std) every way fixes its plane


def _spread(pts: np.ndarray) -> float:
    """Smallest standard deviation of the points' plan positions over all directions (the
    definition; the model computes it from a facet's running sums, ``Facet.spread``)."""
    if len(pts) < 3:
        return 0.0
    d = pts[:, :2] - pts[:, :2].mean(axis=0)
    return float(np.sqrt(max(0.0, np.linalg.eigvalsh(d.T @ d / len(pts))[0])))


class Facet:
    """One planar face z = a + b x + c y (world), fitted to its points.

    The fit is incremental: ``sums`` are the running sums of the facet's points about
    ``origin`` (a point of the facet: small numbers, exact differences) --
    n, Sx, Sy, Sz, Sxx, Sxy, Syy, Sxz, Syz -- and ``fit`` solves the normal equations of
    ``GroundModel._fit`` (the least-squares plane with the slope prior) from them, a
    2 x 2 system in plain floats instead of a fresh ``lstsq`` over every point at every
    touch-down. A point taken updates the sums (``take``); a facet that loses points
    (forgotten, replaced) has them recomputed from the points it keeps
    (``GroundModel._rebuild``): a removal never subtracts, so no rounding builds up
    however long the model runs."""

    __slots__ = ("coef", "prior", "origin", "sums")

    def __init__(self, coef: np.ndarray, prior: np.ndarray,
                 origin: Optional[Sequence[float]] = None):
        self.coef = np.array(coef, float)      # (a, b, c)
        self.prior = np.array(prior, float)    # (b, c): slope prior
        # the running sums' reference point (world) and the sums about it
        self.origin = [0.0, 0.0, 0.0] if origin is None else [float(v) for v in origin]
        self.sums: List[float] = [0] + [0.0] * 8   # n, Sx, Sy, Sz, Sxx, Sxy, Syy, Sxz, Syz

    def z(self, xy: np.ndarray) -> np.ndarray:
        return self.coef[0] + xy[..., 0] * self.coef[1] + xy[..., 1] * self.coef[2]

    def copy(self) -> "Facet":
        c = Facet(self.coef, self.prior, self.origin)
        c.sums = list(self.sums)
        return c

    @property
    def n(self) -> int:
        """Points in the facet."""
        return int(self.sums[0])

    def take(self, q: np.ndarray) -> None:
        """Add world point ``q`` to the running sums."""
        _accumulate(self.sums, self.origin, q)

    def fit(self, w: float, q: Optional[np.ndarray] = None) -> np.ndarray:
        """(a, b, c) of the facet's points (and ``q`` if given, without taking it): the
        least squares of ``GroundModel._fit`` with the prior weighing ``w``, from the
        sums (centred: the normal equations of the slope about the centroid)."""
        s = self.sums
        if q is not None:
            s = list(s)
            _accumulate(s, self.origin, q)
        n, sx, sy, sz, sxx, sxy, syy, sxz, syz = s
        cx, cy, cz = sx / n, sy / n, sz / n
        w2 = w * w
        pb, pc = self.prior.tolist()
        a11, a12, a22 = sxx - sx * cx + w2, sxy - sx * cy, syy - sy * cy + w2
        r1, r2 = sxz - sx * cz + w2 * pb, syz - sy * cz + w2 * pc
        det = a11 * a22 - a12 * a12              # > 0: w > 0 (prior_weight > 0)
        b = (a22 * r1 - a12 * r2) / det
        c = (a11 * r2 - a12 * r1) / det
        ox, oy, oz = self.origin
        return np.array([cz + oz - (cx + ox) * b - (cy + oy) * c, b, c])

    def spread(self) -> float:
        """``_spread`` of the facet's points, from the sums: the smallest standard
        deviation of their plan positions over all directions (0 below 3 points)."""
        n, sx, sy, _, sxx, sxy, syy, _, _ = self.sums
        if n < 3:
            return 0.0
        vxx, vxy, vyy = (sxx - sx * sx / n) / n, (sxy - sx * sy / n) / n, (syy - sy * sy / n) / n
        low = 0.5 * (vxx + vyy) - math.hypot(0.5 * (vxx - vyy), vxy)   # smaller eigenvalue
        return math.sqrt(max(0.0, low))


def _accumulate(s: List[float], origin: List[float], q: np.ndarray) -> None:
    """Add point ``q`` (world) to running sums ``s`` about ``origin`` (``Facet.sums``)."""
    x, y, z = q.tolist()
    ox, oy, oz = origin
    x, y, z = x - ox, y - oy, z - oz
    s[0] += 1
    s[1] += x
    s[2] += y
    s[3] += z
    s[4] += x * x
    s[5] += x * y
    s[6] += y * y
    s[7] += x * z
    s[8] += y * z


class GroundModel:
    """Facets of felt ground, in a world-fixed frame (see the module docstring)."""

    __slots__ = ("p", "pts", "facet_of", "facets", "added", "rejected", "_shape_cache",
                 "_member_cache", "_crease_cache", "_query_cache", "_group_cache")

    def __init__(self, p: GroundModelConfig):
        self.p = p
        self.pts = np.zeros((0, 3))            # world points, oldest first
        self.facet_of = np.zeros(0, int)       # facet index of each point
        self.facets: List[Facet] = []
        self.added = 0                         # evidence points taken
        self.rejected = 0                      # points overwritten by newer ones nearby
        # what is derived from the points and planes, until the model changes (_changed)
        self._shape_cache: Optional[np.ndarray] = None     # (_shapes)
        self._member_cache: Optional[np.ndarray] = None    # (_members)
        self._crease_cache: Optional[float] = None         # (crease)
        self._query_cache: Optional[tuple] = None          # (_queries, for height)
        self._group_cache: Optional[tuple] = None          # (_groups)

    def _changed(self) -> None:
        """The points or planes changed: every cache derived from them is stale."""
        self._shape_cache = self._member_cache = self._crease_cache = None
        self._query_cache = self._group_cache = None

    def copy(self) -> "GroundModel":
        c = GroundModel(self.p)
        c.pts, c.facet_of = self.pts.copy(), self.facet_of.copy()
        c.facets = [f.copy() for f in self.facets]
        c.added, c.rejected = self.added, self.rejected
        return c

    @property
    def empty(self) -> bool:
        return len(self.pts) == 0

    # ------------------------------------------------------------------ evidence
    def add(self, points: np.ndarray, near: Optional[np.ndarray] = None) -> None:
        """Take world points on the surface (touch-downs, or any other evidence).
        ``near``: the body position, to forget points far from it."""
        for q in np.atleast_2d(np.asarray(points, float)):
            if all_set(np.isfinite(q)):
                self._add_one(q)
        if near is not None and len(self.pts):
            d = np.hypot(self.pts[:, 0] - near[0], self.pts[:, 1] - near[1])
            keep = d <= self.p.forget_distance
            if not all_set(keep):
                self._keep(keep)

    def add_plane(self, points: np.ndarray) -> None:
        """Take points known to lie on one plane (the feet of the standing robot: the
        model's first facet), fitted without a prior."""
        pts = np.atleast_2d(np.asarray(points, float))
        pts = pts[np.isfinite(pts).all(axis=1)]
        if len(pts) < 3:
            return
        A = np.c_[np.ones(len(pts)), pts[:, :2]]
        coef = np.linalg.lstsq(A, pts[:, 2], rcond=None)[0]
        self.facets.append(Facet(coef, coef[1:]))
        self.pts = np.vstack([self.pts, pts])
        self.facet_of = np.append(self.facet_of, np.full(len(pts), len(self.facets) - 1))
        self.added += len(pts)
        self._rebuild(len(self.facets) - 1)
        self._refit(len(self.facets) - 1)

    def _add_one(self, q: np.ndarray) -> None:
        p = self.p
        if len(self.pts):
            # the ground is where it was felt last: older points of other facets here go
            d = np.hypot(self.pts[:, 0] - q[0], self.pts[:, 1] - q[1])
            close = d < p.replace_radius
            if any_set(close):
                dz = np.abs(self.pts[close, 2] - q[2])
                stale = np.zeros(len(self.pts), bool)
                stale[np.flatnonzero(close)[dz > p.facet_tol]] = True
                if any_set(stale):
                    self.rejected += count(stale)
                    self._keep(~stale)
        k = self._facet_for(q)
        self.pts = np.concatenate((self.pts, q[None, :]))
        self.facet_of = np.concatenate((self.facet_of, [k]))
        self.facets[k].take(q)
        self.added += 1
        if len(self.pts) > p.memory:
            keep = np.ones(len(self.pts), bool)
            keep[: len(self.pts) - p.memory] = False
            self._keep(keep)
        self._refit(self.facet_of[-1])

    def _facet_for(self, q: np.ndarray) -> int:
        """Index of the facet ``q`` belongs to: the nearest plane within ``facet_tol`` of
        ``q`` for a facet whose points fix its plane (spread at least ``_ESTABLISHED``
        in every direction in plan); for a younger one (points in a row fix no slope
        across it), the plane refitted with ``q`` must pass within ``facet_tol`` of all
        its points and ``q``; a new facet if none takes it."""
        tol = self.p.facet_tol
        cand = []
        x, y, z = q.tolist()
        for k, f in enumerate(self.facets):
            a, b, c = f.coef.tolist()
            cand.append((abs(z - (a + x * b + y * c)), k))      # (Facet.z, in floats)
        w = self.p.prior_weight * _PRIOR_LEVER
        for r, k in sorted(cand):
            f = self.facets[k]
            if f.spread() >= _ESTABLISHED:   # a plane its points fix: within tol
                if r <= tol:
                    return k
                continue
            # a young facet (its slope is mostly prior): does a plane through it and q
            # still pass within tolerance of all of them?
            pts = np.vstack([self.pts[self.facet_of == k], q[None, :]])
            coef = f.fit(w, q)
            if float(np.abs(pts[:, 2] - coef[0] - pts[:, :2] @ coef[1:]).max()) <= tol:
                return k
        # a new facet: through q, with the slope of the ground it was found from
        prior = np.zeros(2)
        if len(self.pts):
            j = int(np.argmin(np.hypot(self.pts[:, 0] - q[0], self.pts[:, 1] - q[1])))
            prior = self.facets[self.facet_of[j]].coef[1:].copy()
        a = q[2] - q[0] * prior[0] - q[1] * prior[1]
        self.facets.append(Facet(np.r_[a, prior], prior, origin=q.tolist()))
        return len(self.facets) - 1

    def _keep(self, keep: np.ndarray) -> None:
        """Keep only the points ``keep``; drop facets left without points; refit the
        facets that lost points (the others' fits do not change)."""
        lost = set(self.facet_of[~keep].tolist())
        self.pts, self.facet_of = self.pts[keep], self.facet_of[keep]
        self._changed()
        used = sorted(set(self.facet_of.tolist()))
        if len(used) != len(self.facets):
            remap = {k: n for n, k in enumerate(used)}
            self.facets = [self.facets[k] for k in used]
            self.facet_of = np.array([remap[int(k)] for k in self.facet_of], int)
            lost = set(remap[k] for k in lost if k in remap)
        for k in sorted(lost):
            self._rebuild(k)
            self._refit(k)

    def _rebuild(self, k: int) -> None:
        """Facet ``k``'s running sums anew from its points, about the first of them."""
        f = self.facets[k]
        pts = self.pts[self.facet_of == k]
        f.origin = pts[0].tolist()
        d = pts - pts[0]
        x, y, z = d[:, 0], d[:, 1], d[:, 2]
        f.sums = [len(pts)] + [float(v) for v in (x.sum(), y.sum(), z.sum(), x @ x, x @ y,
                                                   y @ y, x @ z, y @ z)]

    def _refit(self, k: int) -> None:
        """Facet ``k``'s plane from its running sums (``Facet.fit``: ``_fit``'s least
        squares, incrementally)."""
        self._changed()
        f = self.facets[k]
        f.coef = f.fit(self.p.prior_weight * _PRIOR_LEVER)

    def _fit(self, pts: np.ndarray, prior: np.ndarray) -> np.ndarray:
        """(a, b, c): least squares of ``pts`` about their centroid, the slope prior
        ``prior`` weighing like ``prior_weight`` points at 0.1 m. The definition of the
        fit; the model keeps it incrementally (``Facet.fit``, equal to this up to
        rounding: tests/test_ground_model.py)."""
        c = pts.mean(axis=0)
        d = pts - c
        w = self.p.prior_weight * _PRIOR_LEVER
        A = np.vstack([d[:, :2], w * np.eye(2)])
        b = np.r_[d[:, 2], w * prior]
        slope = np.linalg.lstsq(A, b, rcond=None)[0]
        return np.r_[c[2] - c[0] * slope[0] - c[1] * slope[1], slope]

    # ---------------------------------------------------------------- prediction
    def height(self, xy: np.ndarray) -> np.ndarray:
        """(n,) predicted surface height z at the world points ``xy`` (n, 2); NaN where
        the model is empty.

        Asked every tick for the swinging feet (a few queries, tens of points): the
        facets' planes and the points grouped by facet are cached until the model
        changes (``_queries``), the squared distance of each query to each facet's
        nearest point is one ``minimum.reduceat`` over the groups, and the choice
        between the two nearest facets is made per query in plain floats -- the same
        numbers as the all-arrays form (``_height_arrays``, tests/test_ground_model.py)
        at a third of its numpy calls."""
        xy = np.atleast_2d(np.asarray(xy, float))
        n = len(xy)
        if self.empty:
            return np.full(n, np.nan)
        coef, grouped, starts, shapes = self._queries()
        z = coef[:, 0] + xy @ coef[:, 1:].T                        # (n, nf)
        if len(coef) == 1:
            return z[:, 0]
        if starts is None:              # (a facet without points: never kept, _keep)
            return self._height_arrays(xy)
        dx = xy[:, None, :] - grouped[None, :, :]
        d2 = (dx * dx).sum(axis=2)                                 # (n, points) squared
        # squared distance of each query to each facet's nearest point
        dist = np.minimum.reduceat(d2, starts, axis=1)             # (n, nf)
        order = np.argsort(dist, axis=1)[:, :2].tolist()
        band = self.p.blend_band
        out = []
        for zi, di, (k1, k2) in zip(z.tolist(), dist.tolist(), order):
            z1, z2 = zi[k1], zi[k2]
            shape = shapes[k1][k2] if math.sqrt(di[k2]) - math.sqrt(di[k1]) <= band else 0
            out.append(min(z1, z2) if shape > 0 else max(z1, z2) if shape < 0 else z1)
        return np.array(out)

    def _height_arrays(self, xy: np.ndarray) -> np.ndarray:
        """``height`` of (n, 2) world points for a model with two facets or more, all in
        arrays (n x facets x points): the definition ``height`` computes faster."""
        n = len(xy)
        coef = np.array([f.coef for f in self.facets])           # (nf, 3)
        z = coef[:, 0] + xy @ coef[:, 1:].T                        # (n, nf)
        dx = xy[:, None, :] - self.pts[None, :, :2]
        d2 = (dx * dx).sum(axis=2)                                 # (n, points) squared
        # squared distance of each query to each facet's nearest point
        dist = np.where(self._members()[None, :, :], d2[:, None, :], np.inf).min(axis=2)
        order = np.argsort(dist, axis=1)
        rows = np.arange(n)
        k1, k2 = order[:, 0], order[:, 1]
        dist = np.sqrt(dist)
        z1, z2 = z[rows, k1], z[rows, k2]
        shape = np.where(dist[rows, k2] - dist[rows, k1] <= self.p.blend_band,
                         self._shapes()[k1, k2], 0)
        return np.where(shape > 0, np.minimum(z1, z2), np.where(shape < 0, np.maximum(z1, z2), z1))

    def _queries(self) -> tuple:
        """What ``height`` needs of the model, cached until it changes: the planes' (nf, 3)
        coefficients, the points' plan positions grouped by facet
        and the index where each group starts (None if a facet has no points), and
        ``_shapes`` as nested lists."""
        if self._query_cache is None:
            coef = np.array([f.coef for f in self.facets])       # (nf, 3)
            grouped, starts, shapes = self.pts[:, :2], None, None
            if len(coef) > 1:
                order, starts = self._groups()
                if starts is not None:
                    grouped = self.pts[order, :2]
                shapes = self._shapes().tolist()
            self._query_cache = (coef, grouped, starts, shapes)
        return self._query_cache

    def _groups(self) -> tuple:
        """The points grouped by facet (cached until the model changes): (order, starts),
        the point indices sorted by facet (stable) and where each facet's run begins in
        that order -- starts None if a facet has no points (``_keep`` never leaves one)."""
        if self._group_cache is None:
            counts = np.bincount(self.facet_of, minlength=len(self.facets))
            starts = None
            if len(counts) and counts.min() > 0:
                starts = np.zeros(len(counts), int)
                np.cumsum(counts[:-1], out=starts[1:])
            self._group_cache = (np.argsort(self.facet_of, kind="stable"), starts)
        return self._group_cache

    def crease(self) -> float:
        """rad, the sharpest change of surface direction between two facets (0 for one
        facet): the angle between the normals of facets whose points fix their plane
        (spread ``_ESTABLISHED`` every way in plan; cached until the model changes). A
        younger facet's slope is not known well enough to stop a walk on: three touch-downs
        within 2 cm put a 30 deg ridge's far face at -27 deg (41 deg of crease: a false
        stop, seed 0 on the simulator's noslip contact). On the 60 deg ridge the walk still
        stops before the body crosses (docs/results.md "The ground model")."""
        if self._crease_cache is None:
            fs = [f.coef.tolist() for f in self.facets if f.spread() >= _ESTABLISHED]
            self._crease_cache = 0.0
            if len(fs) >= 2:
                n = np.array([[-b, -c, 1.0] for _, b, c in fs])
                n /= np.sqrt((n * n).sum(axis=1))[:, None]          # (np.linalg.norm)
                cos = np.minimum(np.maximum(n @ n.T, -1.0), 1.0)    # (np.clip, cheaper)
                self._crease_cache = float(np.arccos(cos.min()))
        return self._crease_cache

    def _members(self) -> np.ndarray:
        """(nf, points) bool: which points belong to which facet (cached with the shapes)."""
        if self._member_cache is None:
            self._member_cache = self.facet_of[None, :] == np.arange(len(self.facets))[:, None]
        return self._member_cache

    def _shapes(self) -> np.ndarray:
        """(nf, nf) ``_shape`` of every facet pair (cached until the model changes), all
        pairs at once: every facet's plane over every point, then per pair whether all
        of one facet's points lie below (above) the other's plane by ``facet_tol``."""
        if self._shape_cache is None:
            coef = np.array([f.coef for f in self.facets])           # (nf, 3)
            x, y = self.pts[:, 0:1], self.pts[:, 1:2]
            over = coef[:, 0] + x * coef[:, 1] + y * coef[:, 2] - self.pts[:, 2:3]   # (P, nf)
            tol = self.p.facet_tol
            members = self._members().astype(int)                    # (nf, P)
            # [a, b]: all of facet a's points are below (above) facet b's plane
            below = members @ (~(over > tol)).astype(int) == 0
            above = members @ (~(over < -tol)).astype(int) == 0
            m = np.where(below & below.T, 1, np.where(above & above.T, -1, 0))
            np.fill_diagonal(m, 0)
            self._shape_cache = m
        return self._shape_cache

    def _shape(self, k1: int, k2: int) -> int:
        """+1: facets k1, k2 meet at a convex crease (each lies below the other's plane
        at its own points, i.e. the other plane is above it: a ridge); -1: concave (a
        valley); 0: the planes do not cross between the points (a step)."""
        p1 = self.pts[self.facet_of == k1]
        p2 = self.pts[self.facet_of == k2]
        f1, f2 = self.facets[k1], self.facets[k2]
        a = f2.z(p1[:, :2]) - p1[:, 2]          # facet 2's plane over facet 1's points
        b = f1.z(p2[:, :2]) - p2[:, 2]
        tol = self.p.facet_tol
        if (a > tol).all() and (b > tol).all():
            return 1
        if (a < -tol).all() and (b < -tol).all():
            return -1
        return 0


class GroundFootholds(FootholdSource):
    """The ground model as the controller's foothold source (see the module docstring).

    A ``footholds.FootholdSource`` (``heights``, ``observe``, ``copy``)."""

    name = "ground-model"
    #: heights are where the ground is *expected* (touch-down flies the swing there),
    #: not offsets added to the gait's feet
    expects = True

    def __init__(self, p: GroundModelConfig):
        self.p = p
        self.model = GroundModel(p)
        self.pos = np.zeros(3)                 # body position, model frame
        self.anchor = np.zeros((6, 3))         # world point of each support foot
        self.anchored = np.zeros(6, bool)
        self.was_landed = np.zeros(6, bool)
        self.expect = np.zeros(6)             # m, the last heights given
        self.last_t: Optional[float] = None
        self.resets = 0

    def copy(self) -> "GroundFootholds":
        c = GroundFootholds(self.p)
        c.model = self.model.copy()
        c.pos, c.anchor, c.anchored = self.pos.copy(), self.anchor.copy(), self.anchored.copy()
        c.was_landed, c.expect = self.was_landed.copy(), self.expect.copy()
        c.last_t, c.resets = self.last_t, self.resets
        return c

    def reset(self) -> None:
        """Forget everything (the robot stood up again: its feet are somewhere new)."""
        self.model = GroundModel(self.p)
        self.pos = np.zeros(3)
        self.anchored[:] = False
        self.was_landed[:] = False
        self.resets += 1

    def heights(self, q: FootholdQuery) -> Optional[np.ndarray]:
        """(6,) expected ground offset of each swinging foot at its touch-down point,
        along the body z axis, relative to the gait's stance plane; 0 for a foot in
        stance (it stands on the ground it found: touch-down keeps that offset); None
        before anything was felt (the plane)."""
        if self.model.empty or q.rotation is None:
            return None
        swing = ~q.stance
        self.expect = np.zeros(6)
        if any_set(swing):
            pts = np.array(q.landing[swing], float)
            pts[:, 2] = q.gait.neutral[swing, 2]   # the stance plane, not the swing lift
            w = self._world(pts, q.pose, q.pivot, q.rotation)
            h = self.model.height(w[:, :2])
            self.expect[swing] = (h - w[:, 2]) / max(float(q.rotation[2, 2]), 0.3)
        return self.expect.copy()

    def _world(self, feet: np.ndarray, pose, pivot: np.ndarray, R: np.ndarray) -> np.ndarray:
        rx, ry = pose.rotation
        posed = kinematics.body_pose_feet(feet, pose.translation, rx=rx, ry=ry, pivot=pivot)
        return self.pos + posed @ R.T

    def observe(self, o: FootholdObservation) -> None:
        """Odometry from the feet in stance, evidence from the feet that landed.

        A foot that lands early (before the end of its swing) still moves horizontally
        to its touch-down point in the gait; it becomes an odometry anchor only when
        its stance begins (the gait's stance and on the ground), while its contact
        point is evidence at once."""
        if self.last_t is not None and not 0.0 <= o.t - self.last_t <= self.p.gap:
            self.reset()                        # not on its feet meanwhile: start again
        self.last_t = o.t
        rx, ry = o.pose.rotation
        posed = kinematics.body_pose_feet(o.feet, o.pose.translation, rx=rx, ry=ry,
                                          pivot=o.pivot)
        rel = posed @ o.rotation.T               # foot - body, world axes
        standing = o.support & o.stance
        keep = standing & self.anchored
        if any_set(keep):
            self.pos = (self.anchor[keep] - rel[keep]).sum(axis=0) / count(keep)   # mean
        self.anchored &= standing
        new = standing & ~self.anchored
        if any_set(new):
            self.anchor[new] = self.pos + rel[new]
            self.anchored |= new
        if self.model.empty:
            if count(standing) >= 3:             # the ground it stands on: one facet
                self.model.add_plane(self.pos + rel[standing])
        else:
            felt = o.landed & ~self.was_landed
            if any_set(felt):
                pts = self.pos + rel[felt]
                pts[:, 2] += self._relocalize(pts)
                self.model.add(pts, near=self.pos)
        self.was_landed[:] = o.landed

    def crease(self) -> float:
        """rad, the sharpest change of surface direction the model knows
        (``GroundModel.crease``)."""
        return self.model.crease()

    def _relocalize(self, pts: np.ndarray) -> float:
        """Vertical drift correction (m) from touch-downs on known ground: where a foot
        lands within ``facet_tol`` of the model's prediction, the difference is the
        odometry's drift since that ground was felt (feet that slip down a roof, the
        attitude error); ``relocalize_gain`` of it moves the robot (its position and
        anchors) back onto the map. A surprise (further off) is new ground, not drift."""
        gain = self.p.relocalize_gain
        r = pts[:, 2] - self.model.height(pts[:, :2])
        known = np.abs(r) <= self.p.facet_tol
        if not any_set(known) or gain == 0.0:
            return 0.0
        c = -gain * (float(r[known].sum()) / count(known))    # (the mean)
        self.pos[2] += c
        self.anchor[:, 2] += c
        return c
