"""Touch-down detection and foothold height adaptation (foot contact sensors).

The paper's robot has foot pressure sensors; its gait (eq. 13-19) still puts
every foot on one plane parallel to the body. That plane is wrong beyond a
ridge or valley crease: the feet there hang in the air or dig into the roof
(docs/results.md, Test 2). With contact sensors a foot can *find* the ground.
The Muto has none (``hal.FootContacts`` is optional and ``touchdown.enabled``
is off in ``config/muto.yaml``); the simulator has them, and a robot with foot
switches added gets this by implementing the interface.

Every foot ``i`` carries a height offset ``dz[i]`` (m, along the body z axis,
added to the gait's foot target before the posture compensation): the height
of the ground under that foot relative to the gait's nominal stance plane, as
the foot last found it.

* Swing: the foot flies the gait's curve shifted by ``dz[i]`` (it expects the
  ground where it left it). A contact in the late part of the swing
  (``u >= accept_from``; earlier contacts are the lift-off scraping) means
  the ground is higher than expected: ``dz[i]`` becomes the foot's height at
  that moment and the foot keeps it for the rest of the swing (it still moves
  horizontally to its touch-down point).
* Touch-down without contact: a foot about to end its swing (``plan``) that
  has not touched yet *searches*: the gait pauses before its last swing tick
  (so the other feet are still down: in a tripod the next set lifts only when
  this one has landed) and ``dz[i]`` goes down at ``search_speed`` until
  contact. At ``reach`` below the stance plane (the leg's range) the body is
  lowered instead -- a pure translation of the feet on the ground, never a
  tilt toward the probing foot, which over an edge would tip the robot after
  it. A foot ``max_depth`` below the feet on the ground without contact (or
  with no leg travel left to lower the body) is ``missing`` (a roof edge, a
  hole): it is no
  support, the gait stays frozen (every other foot down: no further lift-off
  that could leave fewer than three feet on the roof) and the controller
  latches the supervisor fault ``foothold`` (HOLD). From there the operator
  sits the robot down (the sit ramp starts from where the legs are) or
  disarms.
* Stance: the foot keeps its offset. A stance foot that has lost contact for
  ``LOST_TICKS`` ticks in a row (the body moved on over a crease, or the foot
  slips off an edge) is lowered at ``search_speed`` until it touches again;
  at ``reach`` it is ``missing`` as above.
* Leaning away: while a foot probes (in proportion to how deep it is below
  where it expected the ground) or has found nothing, the body shifts up to
  ``retreat`` away from it (at ``search_speed``), so the CoG never heads for
  a foothold nobody has felt; walking backward off an eave the rear feet
  reach the edge together and the four others must carry the robot.
* Levelling: the best-fit plane ``a + b x + c y`` of the offsets of the feet
  on the ground (not a searching or missing one) over their neutral
  footholds is removed at ``level_rate`` (m/s at the feet). Removing a
  plane from feet that stand on the ground tilts/raises the body, so the body
  comes to lie parallel to the mean ground under it and every leg stays in the
  middle of its range; the offsets that remain are the ground's non-planar
  part (the crease).

``on_missing: continue`` (``stop_on_missing=False``) instead walks on with a
foot that found nothing (it stays at ``reach`` and counts as support, as
the plane-footed gait would have it): for ground the legs cannot follow, at
the price of no edge stop.

Without contact data (``contacts is None``: a failed read) the offsets are
frozen (applied, not updated) and a pause in progress stays paused. Disabled
(``touchdown.enabled: false``, a robot without sensors) the output is the
gait's, unchanged.

Pure logic, numbers in and out; ``update`` changes ``TouchdownState`` in place.
"""
from dataclasses import dataclass
from typing import Dict, Optional, Tuple

import numpy as np


LOST_TICKS = 3     # a stance foot without contact this many ticks in a row has lost the ground


@dataclass(frozen=True)
class TouchdownParams:
    enabled: bool = False
    search_speed: float = 0.1      # m/s, a foot lowered looking for the ground
    max_depth: float = 0.055       # m below the feet on the ground: deeper = no ground
    reach: float = 0.04            # m, lowest a foot goes below the stance plane (legs)
    max_rise: float = 0.03         # m above it: a foot never stands higher (joint range)
    retreat: float = 0.03          # m, body shift away from a probing / missing foot
    accept_from: float = 0.5       # swing time u from which a contact is a touch-down
    level_rate: float = 0.05       # m/s at the feet, removal of the offsets' mean plane
    stop_on_missing: bool = True   # no ground within reach: stop (True) or walk on (False)
    level_to_probe: bool = False   # the levelling follows a probing foot too (ridges; unsafe
                                   # at an edge: the body leans toward the unfelt foothold)

    @classmethod
    def from_config(cls, cfg) -> "TouchdownParams":
        t = getattr(cfg, "touchdown", None)
        if t is None:
            return cls()
        return cls(enabled=t.enabled, search_speed=t.search_speed, max_depth=t.max_depth,
                   reach=t.reach, retreat=t.retreat, max_rise=t.max_rise, accept_from=t.accept_from, level_rate=t.level_rate,
                   stop_on_missing=t.stop_on_missing, level_to_probe=t.level_to_probe)


class TouchdownState:
    """Per-foot offsets and flags (one per controller, updated in place)."""

    __slots__ = ("dz", "landed", "searching", "missing", "was_swing", "hold", "lost", "shift",
                 "last")

    def __init__(self) -> None:
        self.dz = np.zeros(6)                   # m, ground under each foot vs nominal plane
        self.landed = np.zeros(6, bool)         # contact found since the last lift-off
        self.searching = np.zeros(6, bool)      # end of swing, lowered to find the ground
        self.missing = np.zeros(6, bool)        # searched as deep as allowed, found nothing
        self.was_swing = np.zeros(6, bool)      # swinging last tick
        self.hold = False                       # a foot searches: pause the gait
        self.lost = np.zeros(6, int)            # stance ticks in a row without contact
        self.shift = np.zeros(2)                # m, feet x/y offset: body leaning away
        self.last = np.zeros(6)                 # m, last commanded height vs the stance plane

    def copy(self) -> "TouchdownState":
        c = TouchdownState()
        c.dz, c.landed, c.searching = self.dz.copy(), self.landed.copy(), self.searching.copy()
        c.missing, c.was_swing, c.hold = self.missing.copy(), self.was_swing.copy(), self.hold
        c.lost, c.shift, c.last = self.lost.copy(), self.shift.copy(), self.last.copy()
        return c


def apply(ts: TouchdownState, feet: np.ndarray) -> np.ndarray:
    """The gait's feet with the current offsets (no update)."""
    out = np.array(feet, float)
    out[:, 2] += ts.dz
    out[:, :2] += ts.shift
    return out


def plan(tp: TouchdownParams, ts: TouchdownState, swing_u: np.ndarray, du: float,
         legs: np.ndarray, contacts: Optional[np.ndarray]) -> bool:
    """Before the gait step: should the gait pause this tick?

    A swinging foot that would end its swing this tick (``u + du >= 1``; ``du``
    = dt / swing time) without having touched the ground starts searching, and
    the gait holds *before* its last swing tick -- so the other feet are still
    down (in a tripod the next set lifts only when this one has landed).
    """
    if not tp.enabled:
        ts.hold = False
        return False
    if contacts is None:            # a failed read: a pause in progress stays paused
        return ts.hold
    if tp.stop_on_missing and ts.missing.any():   # no ground: frozen, all others down
        ts.hold = True
        return True
    for i in range(6):
        if legs[i] and swing_u[i] >= 0.0 and not ts.landed[i] and not ts.missing[i] \
                and swing_u[i] + du >= 1.0 - 1e-9:
            ts.searching[i] = True
    ts.hold = bool(ts.searching.any())
    return ts.hold


def update(tp: TouchdownParams, ts: TouchdownState, feet: np.ndarray, swing_u: np.ndarray,
           nominal_z: np.ndarray, neutral_xy: np.ndarray, legs: np.ndarray,
           contacts: Optional[np.ndarray], dt: float) -> Tuple[np.ndarray, np.ndarray]:
    """After the gait step. Returns (feet (6, 3) with the offsets, support mask (6,)).

    feet       -- the gait's feet this tick (nominal body frame, m)
    swing_u    -- ``gait.swing_progress``: u in [0, 1] for a swinging foot, -1 otherwise
    nominal_z  -- (6,) the gait's stance height of each foot (its ground, m)
    neutral_xy -- (6, 2) neutral footholds (for the levelling plane)
    legs       -- (6,) bool, the legs that walk (False: a parked, failed leg)
    contacts   -- (6,) bool from the foot sensors, or None (frozen offsets)
    The support mask is True for feet on the ground: in stance or landed early,
    not searching, not missing (with ``stop_on_missing``), not parked.
    """
    support = (swing_u < 0.0) & legs
    if not tp.enabled:
        ts.hold = False
        return apply(ts, feet), support
    if contacts is None:        # a failed read: frozen
        return apply(ts, feet), support & ~ts.missing
    c = np.asarray(contacts, bool)
    dz = ts.dz
    base = np.array(feet[:, 2], float)   # the foot height before its offset
    step_v = tp.search_speed * dt
    for i in range(6):
        if not legs[i]:
            continue
        u = swing_u[i]
        if u < 0.0:                                    # stance: keep the ground it found
            ts.was_swing[i] = ts.searching[i] = False
            ts.lost[i] = 0 if c[i] else ts.lost[i] + 1
            if ts.landed[i] and ts.lost[i] >= LOST_TICKS and not ts.missing[i]:
                # it lost the ground (the body moved on over a crease, or it slips off
                # an edge): follow the ground down (not for a flicker of a light foot)
                dz[i] -= step_v
                if dz[i] <= -tp.reach:
                    dz[i] = -tp.reach
                    ts.missing[i] = True
            continue
        if not ts.was_swing[i]:                        # lift-off: a new touch-down cycle
            ts.landed[i] = ts.searching[i] = ts.missing[i] = False
        ts.was_swing[i] = True
        if ts.landed[i]:
            base[i] = nominal_z[i]                     # on the ground it found
            continue
        if c[i] and (u >= tp.accept_from or ts.searching[i]):
            # the ground is where the foot was commanded last tick (the contact this
            # sample reports is of that command); a foot standing higher than max_rise
            # would leave the joint range: it presses down there instead
            dz[i] = min(ts.last[i], tp.max_rise)
            base[i] = nominal_z[i]
            ts.landed[i] = True
            ts.searching[i] = False
        elif ts.searching[i]:
            _search(tp, ts, i, legs, swing_u, base[i] - nominal_z[i], step_v)
    stop = tp.stop_on_missing and bool(ts.missing.any())
    ts.hold = bool(ts.searching.any()) or stop
    fit = legs & ~ts.missing
    if not tp.level_to_probe:
        fit &= ~ts.searching
    if not stop and tp.level_rate > 0.0 and fit.sum() >= 3:
        # remove the offsets' best-fit plane (rate limited): the body follows the ground
        # the feet stand on -- never a foot still probing (the body would lean over an
        # edge toward it; a searching foot gets more reach by the body lowering instead)
        coef = _plane_fit(neutral_xy, fit) @ dz[fit]
        plane = coef[0] + neutral_xy @ coef[1:]
        worst = float(np.abs(plane[fit]).max())
        if worst > 0.0:
            k = min(1.0, tp.level_rate * dt / worst)
            step = k * plane
            step[~legs] = 0.0
            dz[:] = np.clip(dz - step, -tp.reach, tp.max_rise)
    # Lean away from the unknown: while a foot probes (more the deeper it goes) or
    # has found nothing, the body shifts away from it (all feet move toward it in the
    # body frame), so the CoG never heads for a foothold nobody has felt.
    target = np.zeros(2)
    if tp.retreat > 0.0:
        for i in np.flatnonzero(legs & (ts.searching | (ts.missing & tp.stop_on_missing))):
            d = neutral_xy[i]
            n = float(np.hypot(d[0], d[1]))
            if n > 0.0:
                w = 1.0 if ts.missing[i] else min(1.0, max(0.0, -dz[i]) / tp.reach)
                target += w * d / n
        n = float(np.hypot(target[0], target[1]))
        if n > 1.0:
            target /= n
        target *= tp.retreat
    err = target - ts.shift
    e = float(np.hypot(err[0], err[1]))
    if e > step_v:
        err *= step_v / e
    ts.shift += err
    out = np.array(feet, float)
    out[:, 2] = base + dz
    out[legs, :2] += ts.shift
    ts.last[:] = out[:, 2] - nominal_z
    # on the ground: stance feet, and swinging feet that have landed early
    support = (support | (ts.landed & legs)) & ~ts.searching
    return out, (support & ~ts.missing) if tp.stop_on_missing else support


_PINV: Dict[bytes, np.ndarray] = {}


def _plane_fit(neutral_xy: np.ndarray, fit: np.ndarray) -> np.ndarray:
    """(3, n) least-squares operator: coefficients (a, b, c) of a + b x + c y from the
    offsets of the ``fit`` feet (cached per foothold set: a few of 64 masks occur)."""
    key = neutral_xy.tobytes() + fit.tobytes()
    m = _PINV.get(key)
    if m is None:
        m = np.linalg.pinv(np.c_[np.ones(int(fit.sum())), neutral_xy[fit]])
        if len(_PINV) > 256:
            _PINV.clear()
        _PINV[key] = m
    return m


def _search(tp: TouchdownParams, ts: TouchdownState, i: int, legs: np.ndarray,
            swing_u: np.ndarray, lift: float, step_v: float) -> None:
    """Lower searching foot ``i`` by ``step_v``. At the leg's reach the body is lowered
    instead (all feet on the ground shorten their legs: a pure translation, never a
    tilt toward the foot); deeper than ``max_depth`` below the feet on the ground,
    or with no body travel left, the foot is ``missing``."""
    dz = ts.dz
    ground = legs & ~ts.searching & ~ts.missing & ((swing_u < 0.0) | ts.landed)
    dz[i] -= step_v
    if dz[i] < -tp.reach:
        lower = -tp.reach - dz[i]
        if ground.any() and float(dz[ground].max()) + lower <= tp.max_rise:
            dz[ground] += lower
            dz[i] = -tp.reach
        else:
            dz[i] = -tp.reach
            ts.searching[i] = False                   # no travel left: nothing within reach
            ts.missing[i] = True
            return
    ref = float(dz[ground].mean()) if ground.any() else 0.0
    if lift + dz[i] - ref <= -tp.max_depth:
        ts.searching[i] = False                       # nothing there: a roof edge, a hole
        ts.missing[i] = True
