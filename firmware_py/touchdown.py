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
  contact. Where the leg cannot go -- ``reach`` below the stance plane, or
  wherever the controller's IK says no (``reach_ok``) -- the body is lowered
  instead: a pure translation of the feet on the ground, never a tilt toward
  the probing foot, which over an edge would tip the robot after it. A foot ``max_depth`` below the feet on the ground without contact (or
  with no leg travel left to lower the body, for ``limit_wait``) is ``missing`` (a roof edge, a
  hole): it is no support, the gait stays frozen (every other foot down: no
  further lift-off that could leave fewer than three feet on the roof) and
  the controller
  latches the supervisor fault ``foothold`` (HOLD). From there the operator
  sits the robot down (the sit ramp starts from where the legs are) or
  disarms.
* Stance: the foot keeps its offset, contact or not (a foot unloads when the
  body starts to tip; lowering it after the ground then would push the body
  over further).
* Hold check: in the first ``hold_check`` s of its stance, while three or fewer
  feet are on the ground (the robot relies on each), a foot whose contact reads open
  ``hold_open`` s in all has no ground: it touched the very edge of the roof
  and is off it as it takes the load. It is ``lost`` (missing), the gait
  freezes, the feet in the air go back down (``back_speed``) and the walk stops
  (``foothold``), leaning away from it.
* Leaning away: while a foot probes (in proportion to how deep it is below
  where it expected the ground) or has found nothing, the body shifts up to
  ``retreat`` away from it (at ``search_speed``), so the CoG never heads for
  a foothold nobody has felt; walking backward off an eave the rear feet
  reach the edge together and the four others must carry the robot. The
  probing foot itself keeps its x/y (moving it would take it out of reach).
* Levelling: the best-fit plane ``a + b x + c y`` of the offsets of the feet
  on the ground (not a missing one) over their neutral footholds is removed
  at ``level_rate`` (m/s at the feet); with a ground model (``expect``) the fit
  counts a swinging foot where it is expected to land and the plane's height is
  adjusted so that what remains (a crease under the body) stays inside every
  leg's range (``range_margin``: the stance height adapts to the terrain,
  ``_centre``); while a foot probes the robot holds
  still (no levelling), unless ``level_to_probe``, which also fits the
  probing foot (needed to reach beyond a ridge crest; it leans the body
  toward an edge, docs/results.md). Removing a
  plane from feet that stand on the ground tilts/raises the body, so the body
  comes to lie parallel to the mean ground under it and every leg stays in the
  middle of its range; the offsets that remain are the ground's non-planar
  part (the crease).

``on_missing: continue`` (``stop_on_missing=False``) instead walks on with a
foot that found nothing (it stays at ``reach`` and counts as support, as the
plane-footed gait would have it): for ground the legs cannot follow, at the
price of no edge stop.

Sensor faults: a failed read (``contacts is None``) freezes the offsets and
lets a search in progress wait; ``fault_ticks`` failed reads in a row latch
the supervisor fault ``contacts`` (HOLD). A search ends as ``missing`` after
``max_search_time`` whatever the readings. A switch that never opened during
a whole swing (stuck closed) is not believed -- the foot keeps its offset --
and also latches ``contacts``. A missing stance foot that touches again is
back (not a ``lost`` one: the hold check); the operator's ``reset`` (accepted when ready or disarmed; from a
``foothold`` stop, which keeps the gait frozen, the way out is sit or
disarm) forgets the missing flags. Sitting down stops any search and keeps
the offsets (the per-foot cycle bookkeeping still runs, ``follow``); the
five-leg switch drops the failed leg's offsets. A foot that landed away from
the shared lean-away offset keeps its own offset through its stance (it
cannot slide on the roof) and rejoins the shared one in its next swing. Disabled
(``touchdown.enabled: false``, a robot without sensors) the output is the
gait's, unchanged.

Pure logic, numbers in and out; ``update`` changes ``TouchdownState`` in place.
"""
from typing import Callable, Dict, Optional, Tuple

import numpy as np

from .config import TouchdownConfig
from .masks import all_set, any_set, count


# The parameters ``tp`` are the config's ``TouchdownConfig`` (config.py, ``touchdown:``).


def max_search_time(tp: TouchdownConfig) -> float:
    """s, a search longer than this ends as ``missing`` (whatever the readings)."""
    return 2.0 * (tp.reach + tp.max_depth) / tp.search_speed


class TouchdownState:
    """Per-foot offsets and flags (one per controller, updated in place)."""

    __slots__ = ("dz", "offset", "shift", "landed", "searching", "missing", "was_swing",
                 "opened", "stuck", "last", "search_t", "bad_reads", "lift", "short", "expect",
                 "limit_t", "stance_t", "open_t", "lost", "back")

    def __init__(self) -> None:
        self.dz = np.zeros(6)                   # m, ground under each foot vs nominal plane
        self.offset = np.zeros((6, 2))          # m, x/y added to each foot (leaning away)
        self.shift = np.zeros(2)                # m, the lean-away the feet on the ground share
        self.landed = np.zeros(6, bool)         # contact found since the last lift-off
        self.searching = np.zeros(6, bool)      # end of swing, lowered to find the ground
        self.missing = np.zeros(6, bool)        # searched as deep as allowed, found nothing
        self.was_swing = np.zeros(6, bool)      # swinging last tick
        self.opened = np.zeros(6, bool)         # the switch opened since the last lift-off
        self.stuck = np.zeros(6, bool)          # a whole swing without the switch opening
        self.last = np.zeros(6)                 # m, last commanded height vs the stance plane
        self.search_t = np.zeros(6)             # s, time into the current search
        self.bad_reads = 0                      # contact reads failed in a row
        self.lift = np.zeros(6)                 # m, dz of each foot at its last lift-off
        self.short = np.zeros(6, bool)          # the ground model puts its ground beyond reach
        self.expect = np.full(6, np.nan)        # m, the foothold source's last expectation
        self.limit_t = np.zeros(6)              # s, a searching foot at the end of its travel
        self.stance_t = np.full(6, np.inf)      # s of good reads since its stance began
        self.open_t = np.zeros(6)               # s its contact read open in that check, in all
        self.lost = np.zeros(6, bool)           # missing: it lost its ground taking the load
        self.back = np.zeros(6, bool)           # searching: back down after a foot was lost

    def copy(self) -> "TouchdownState":
        c = TouchdownState()
        for k in self.__slots__:
            v = getattr(self, k)
            setattr(c, k, v.copy() if isinstance(v, np.ndarray) else v)
        return c


def compose(ts: TouchdownState, feet: np.ndarray, swing_u: np.ndarray,
            nominal_z: np.ndarray, legs: np.ndarray) -> np.ndarray:
    """The gait's feet with the current offsets, without updating anything.

    A swinging foot that has landed early stays on the ground it found (its
    height is ``nominal_z + dz``, not the swing curve's); a leg that does not
    walk (parked, failed) is left as the gait has it.
    """
    out = np.array(feet, float)
    base = np.where(ts.landed & (swing_u >= 0.0), nominal_z, out[:, 2])   # early: its ground
    if all_set(legs):                                 # (all six walk: no masks to apply)
        out[:, 2] = base + ts.dz
        out[:, :2] += ts.offset
    else:
        out[legs, 2] = base[legs] + ts.dz[legs]
        out[legs, :2] += ts.offset[legs]
    return out


def support_mask(tp: TouchdownConfig, ts: TouchdownState, swing_u: np.ndarray,
                 legs: np.ndarray) -> np.ndarray:
    """Feet on the ground: in stance or landed early, not searching, not missing (with
    ``stop_on_missing``; walking on, a missing foot counts, as the plane gait has it)."""
    m = ((swing_u < 0.0) | ts.landed) & legs & ~ts.searching & ~(ts.short & ~ts.landed)
    return m & ~ts.missing if tp.stop_on_missing else m


def plan(tp: TouchdownConfig, ts: TouchdownState, swing_u: np.ndarray, du: float,
         legs: np.ndarray, contacts: Optional[np.ndarray]) -> bool:
    """Before the gait step: should the gait pause this tick?

    A swinging foot that would end its swing this tick (``u + du >= 1``; ``du``
    = dt / swing time) without having touched the ground starts searching, and
    the gait holds *before* its last swing tick -- so the other feet are still
    down (in a tripod the next set lifts only when this one has landed).
    """
    if not tp.enabled:
        return False
    if tp.stop_on_missing and any_set(ts.missing):   # no ground: frozen, all others down
        return True
    # (whatever this tick's reading: with a failed read the search just waits -- a foot
    # must never go into stance unprobed)
    # (read as Python values: a foot's own flags are set only after they were read)
    walking, progress, landed, missing, searching, short, expect = (
        a.tolist() for a in (legs, swing_u, ts.landed, ts.missing, ts.searching, ts.short,
                             ts.expect))
    for i in range(6):
        if walking[i] and progress[i] >= 0.0 and not landed[i] and not missing[i] \
                and not searching[i] and not short[i] and progress[i] + du >= 1.0 - 1e-9:
            if expect[i] < -(tp.reach + tp.range_margin):
                # the ground model knows the ground there and that it is out of this
                # leg's reach (the bottom of a valley under the middle legs): the foot
                # waits at its reach, no support, no search, no stop (it is no edge)
                ts.short[i] = True
                continue
            ts.searching[i] = True
            ts.search_t[i] = ts.limit_t[i] = 0.0
    return any_set(ts.searching)


def _liftoff(ts: TouchdownState, swing_u: np.ndarray, legs: np.ndarray) -> None:
    """Per-foot cycle bookkeeping, every tick on every path: a foot that starts a swing
    begins a new touch-down cycle."""
    swinging = (swing_u >= 0.0) & legs
    new = swinging > ts.was_swing                     # (swinging & ~was_swing)
    if any_set(new):                                  # (most ticks: none)
        ts.landed[new] = ts.searching[new] = ts.missing[new] = ts.opened[new] = False
        ts.short[new] = ts.lost[new] = ts.back[new] = False
        ts.lift[new] = ts.dz[new]
    ts.searching &= swinging                          # (searching[~swinging] = False)
    ts.was_swing[:] = swinging


def follow(ts: TouchdownState, feet: np.ndarray, swing_u: np.ndarray, nominal_z: np.ndarray,
           legs: np.ndarray) -> np.ndarray:
    """The gait's feet with the offsets as they are, nothing learned (sitting down, the
    five-leg transition): the cycle bookkeeping still runs, so a foot that lifts off
    really lifts."""
    _liftoff(ts, swing_u, legs)
    out = compose(ts, feet, swing_u, nominal_z, legs)
    ts.last[:] = out[:, 2] - nominal_z
    return out


def stop_search(ts: TouchdownState) -> None:
    """End any search where it is (sitting down: no more probing; offsets kept)."""
    ts.searching[:] = False


def clear_missing(ts: TouchdownState) -> None:
    """The operator's reset: forget which feet found nothing (they count as down)."""
    ts.landed |= ts.missing
    ts.missing[:] = ts.lost[:] = False
    ts.searching[:] = False
    ts.stuck[:] = False


def update(tp: TouchdownConfig, ts: TouchdownState, feet: np.ndarray, swing_u: np.ndarray,
           nominal_z: np.ndarray, neutral_xy: np.ndarray, legs: np.ndarray,
           contacts: Optional[np.ndarray], dt: float,
           reach_ok: Optional[Callable[[int, np.ndarray], bool]] = None,
           expect: Optional[np.ndarray] = None,
           swing_shape: Tuple[float, float, float] = (0.4, 0.5, 0.3),
           level_rate: Optional[float] = None,
           level_ahead: bool = False) -> Tuple[np.ndarray, np.ndarray]:
    """After the gait step. Returns (feet (6, 3) with the offsets, support mask (6,)).

    feet       -- the gait's feet this tick (nominal body frame, m)
    swing_u    -- ``gait.swing_progress``: u in [0, 1] for a swinging foot, -1 otherwise
    nominal_z  -- (6,) the gait's stance height of each foot (its ground, m)
    neutral_xy -- (6, 2) neutral footholds (for the levelling plane and leaning away)
    legs       -- (6,) bool, the legs that walk (False: a parked, failed leg)
    contacts   -- (6,) bool from the foot sensors, or None (a failed read: frozen)
    reach_ok   -- ``f(leg, foot_xyz)``: can the leg put its foot there (the controller's
                  IK with the current body pose)? A probing foot never goes where it
                  cannot: there the body is lowered instead. None: ``reach`` only.
    expect     -- (6,) where a foothold source expects the ground under each foot's
                  touch-down point (the ground model), or None: a swing then flies to
                  the height it left from. A swing goes from its lift-off offset to
                  ``expect`` (clipped to -reach..max_rise) along
                  ``swing_offset`` with ``swing_shape`` = (rise_until,
                  drop_from, the most it moves, m/s); contacts and searches work
                  as without it.
    level_rate -- m/s, the levelling rate (None: ``tp.level_rate``; the ground model,
                  which knows the ground ahead, levels faster)
    level_ahead -- with ``expect``: the levelling counts a swinging foot where it is
                  expected to land (the body turns to the ground ahead before the foot
                  is down; it leans over a crest, too)
    The support mask is ``support_mask``.
    """
    if not tp.enabled:
        return np.array(feet, float), (swing_u < 0.0) & legs
    began = ts.was_swing & (swing_u < 0.0)            # (before _liftoff updates was_swing)
    if any_set(began):
        ts.stance_t[began] = ts.open_t[began] = 0.0
    _liftoff(ts, swing_u, legs)
    ts.expect[:] = np.nan if expect is None else expect
    if contacts is None:
        # a failed read: nothing is learned, a search in progress waits (bounded by
        # max_search_time); the controller counts bad_reads into a fault
        ts.bad_reads += 1
        _time_searches(tp, ts, dt)
        out = compose(ts, feet, swing_u, nominal_z, legs)
        ts.last[:] = out[:, 2] - nominal_z
        return out, support_mask(tp, ts, swing_u, legs)
    ts.bad_reads = 0
    # (the inputs as Python values: the loop reads them per foot)
    c = np.asarray(contacts, bool).tolist()
    walking, progress = legs.tolist(), swing_u.tolist()
    # the hold check counts while the robot relies on its stance feet: three or fewer on
    # the ground (a tripod's other set in the air; not a ripple or a wave, not standing)
    # (the support mask only while some foot is in its check window: about half the ticks)
    relied = tp.stop_on_missing and tp.hold_check > 0.0 \
        and any_set(ts.stance_t < tp.hold_check) \
        and count(support_mask(tp, ts, swing_u, legs)) <= 3
    dz = ts.dz
    step_v = tp.search_speed * dt
    for i in range(6):
        if not walking[i]:
            continue
        u = progress[i]
        if u < 0.0:
            _stance(tp, ts, i, c[i], relied, legs, swing_u, dt)
            continue
        if not c[i]:
            ts.opened[i] = True
        if ts.landed[i]:
            continue
        if c[i] and ts.searching[i]:
            # the ground is where the foot was commanded last tick (the contact this
            # sample reports is of that command) -- unless the switch never opened in
            # the whole swing: stuck closed, it says nothing (the offset stays)
            if ts.opened[i]:
                dz[i] = min(ts.last[i], tp.max_rise)
            ts.stuck[i] = not ts.opened[i]
            ts.landed[i], ts.searching[i] = True, False
        elif c[i] and u >= tp.accept_from and ts.opened[i]:
            # higher ground, found early (a switch that never opened since lift-off
            # is not believed: stuck closed, it would ratchet the foot upward); a
            # foot above max_rise would leave the joint range: it presses down there
            dz[i] = min(ts.last[i], tp.max_rise)
            ts.landed[i] = True
        elif ts.searching[i]:
            _search(tp, ts, i, legs, swing_u, feet[i], nominal_z[i],
                    tp.back_speed * dt if ts.back[i] else step_v, dt, reach_ok)
        elif expect is not None:
            target = min(max(float(expect[i]), -tp.reach), tp.max_rise)
            want = swing_offset(float(ts.lift[i]), target, u, swing_shape[0],
                                swing_shape[1])
            step = swing_shape[2] * dt                # an expectation that jumps (the
            dz[i] += min(step, max(-step, want - dz[i]))    # model learnt): no jump
    ts.stance_t += dt
    _time_searches(tp, ts, dt)
    stop = tp.stop_on_missing and any_set(ts.missing)
    rate = tp.level_rate if level_rate is None else level_rate
    if not stop and rate > 0.0 and (tp.level_to_probe or not any_set(ts.searching)):
        _level(tp, ts, neutral_xy, legs, rate * dt, _level_ground(tp, ts, swing_u, expect,
                                                                  level_ahead))
    _lean_away(tp, ts, neutral_xy, legs, swing_u, step_v)
    out = compose(ts, feet, swing_u, nominal_z, legs)
    ts.last[:] = out[:, 2] - nominal_z
    return out, support_mask(tp, ts, swing_u, legs)


def _stance(tp: TouchdownConfig, ts: TouchdownState, i: int, contact: bool, relied: bool,
            legs: np.ndarray, swing_u: np.ndarray, dt: float) -> None:
    """Stance foot ``i``: it keeps the ground it found. A stance foot that reads no
    contact is NOT lowered after the ground: a foot unloads when the body starts to tip,
    and extending it then pushes the body over further (tried: it tipped the robot off
    the eave, docs/results.md). A missing one that touches again is back (not a lost
    one); early in the stance, while ``relied`` on, the hold check."""
    if contact and (ts.missing[i] and not ts.lost[i] or ts.short[i]):
        ts.missing[i] = ts.short[i] = False           # it has ground again (set down)
        ts.landed[i] = True
    elif relied and ts.stance_t[i] < tp.hold_check and not ts.missing[i] \
            and not ts.short[i]:
        _check_hold(tp, ts, i, contact, legs, swing_u, dt)


def _check_hold(tp: TouchdownConfig, ts: TouchdownState, i: int, contact: bool,
                legs: np.ndarray, swing_u: np.ndarray, dt: float) -> None:
    """The hold check of stance foot ``i`` in the first ``hold_check`` s of its stance,
    as it takes the load (in a tripod: the other set lifts), counted while three or
    fewer feet are on the ground. A contact that reads open ``hold_open`` s in all there
    is no ground: the foot touched the very edge of the roof (the sphere on the eave's
    edge line, closed for a moment, then off it; traced in the sim, docs/results.md "The
    eave with the ground model"). It is ``lost`` (missing, and it stays so when it
    touches again: an edge that flickers is no foothold), so the gait freezes and the
    walk stops (``foothold``), and every foot in the air goes straight down from where
    its frozen swing is, to search for the ground: the robot ends on the five feet that
    hold, leaning away from the lost one. A foot that holds reads open for moments
    while it loads (with the sim's FSR model up to 80 % of the first 0.2 s climbing a
    30 deg face: ``hold_open`` is a trade, docs/results.md). With four or more feet
    down it is not counted: standing (six feet share the weight, an FSR reads open at
    the end of a walk) and in a ripple or a wave (4-5 feet down; the sim's FSR then
    read open 0.17 s on a 4/12 and a 6/12 roof: false stops), where losing one foot
    leaves three. A read that failed (``contacts`` None) does not get here."""
    if contact:
        return
    ts.open_t[i] += dt
    if ts.open_t[i] < tp.hold_open - 1e-9:
        return
    ts.missing[i] = ts.lost[i] = True
    ts.landed[i] = False
    down = legs & (swing_u >= 0.0) & ~ts.landed & ~ts.missing & ~ts.searching & ~ts.short
    if any_set(down):
        ts.searching[down] = ts.back[down] = True
        ts.search_t[down] = ts.limit_t[down] = 0.0


def swing_offset(lift: float, expect: float, u: float, rise_until: float,
                 drop_from: float) -> float:
    """Height offset of a swinging foot at swing progress ``u`` that leaves at ``lift``
    and lands at ``expect``: it rises to higher ground early (by ``rise_until``: the
    foot clears the step or the valley's rising face ahead of it) and goes down to
    lower ground late (from ``drop_from``: it clears the crest it steps over), with a
    smoothstep in between. Pure, scalar."""
    if expect >= lift:
        s = min(1.0, u / rise_until) if rise_until > 0.0 else 1.0
    else:
        s = max(0.0, (u - drop_from) / (1.0 - drop_from)) if drop_from < 1.0 else 0.0
    s = s * s * (3.0 - 2.0 * s)
    return lift + (expect - lift) * s


def _time_searches(tp: TouchdownConfig, ts: TouchdownState, dt: float) -> None:
    if not any_set(ts.searching):                     # (most ticks: no search)
        return
    ts.search_t[ts.searching] += dt
    late = ts.searching & (ts.search_t > max_search_time(tp))
    if late.any():                                    # no answer in time: treat as no ground
        ts.searching[late] = False
        ts.missing[late] = True


def _level_ground(tp: TouchdownConfig, ts: TouchdownState, swing_u: np.ndarray,
                  expect: Optional[np.ndarray], level_ahead: bool) -> Optional[np.ndarray]:
    """The offsets ``_level`` fits with a ground model (``expect``): ``dz``, and with
    ``level_ahead`` a swinging foot (not landed, not searching) where it is expected to
    land; None without one (``dz`` itself)."""
    if expect is None:
        return None
    if not level_ahead:
        return ts.dz.copy()
    ahead = (swing_u >= 0.0) & ~ts.landed & ~ts.searching
    return np.where(ahead, _clip(expect, -tp.reach, tp.max_rise), ts.dz)


def _level(tp: TouchdownConfig, ts: TouchdownState, neutral_xy: np.ndarray,
           legs: np.ndarray, step_max: float, ground: Optional[np.ndarray] = None) -> None:
    """Remove the offsets' best-fit plane (rate limited): the body follows the ground the
    feet stand on -- a probing foot only with ``level_to_probe`` (otherwise the robot
    holds still while a foot probes), never a missing one (the body would lean over the
    edge); at most ``step_max`` (m) per call at any foot. ``ground``: the offsets to fit instead of ``dz`` (with a ground model: a
    swinging foot counts where it is expected to land, so the body turns to the ground
    ahead while the foot is still in the air)."""
    fit = legs & ~ts.missing & ~ts.short
    if not tp.level_to_probe:
        fit &= ~ts.searching
    if count(fit) < 3:
        return
    g = (ts.dz if ground is None else ground)[fit]
    coef = _plane_fit(neutral_xy, fit) @ g
    plane = coef[0] + neutral_xy @ coef[1:]
    on = plane[fit]
    if ground is not None:
        # the ground ahead is known: set the body height for it (touch-down alone knows
        # only the feet that landed, and it lowers the body for a probing foot itself)
        on += _centre(tp, g - on)
        plane[fit] = on
    worst = max(map(abs, on.tolist()))                # (float(np.abs(on).max()))
    if worst > 0.0:
        k = min(1.0, step_max / worst)
        step = k * plane
        if not all_set(legs):
            step[~legs] = 0.0
        ts.dz[:] = _clip(ts.dz - step, -tp.reach, tp.max_rise)
        ts.lift -= step                               # (the same body frame for the swings)


def _centre(tp: TouchdownConfig, residual: np.ndarray) -> float:
    """Body height that keeps every leg inside its range: the offsets left after the
    plane fit (``residual``, the ground's non-planar part: a crease under the body)
    must lie in -reach..max_rise with ``range_margin`` to spare. The best-fit plane puts
    their mean at zero; at a ridge under the middle legs that is +40 / -20 mm for a
    range of -40..+30. Returns the extra offset to remove (m, + lowers the feet, i.e.
    raises the body): none while the residuals fit, the least that makes them fit
    otherwise, the middle of the range when nothing fits."""
    lo_lim, hi_lim = -tp.reach + tp.range_margin, tp.max_rise - tp.range_margin
    r = residual.tolist()
    lo, hi = min(r), max(r)
    over, under = hi - hi_lim, lo_lim - lo
    if over > 0.0 and under > 0.0:
        return 0.5 * (hi + lo) - 0.5 * (hi_lim + lo_lim)
    if over > 0.0:
        return min(over, max(0.0, lo - lo_lim))
    if under > 0.0:
        return -min(under, max(0.0, hi_lim - hi))
    return 0.0


def _lean_away(tp: TouchdownConfig, ts: TouchdownState, neutral_xy: np.ndarray,
               legs: np.ndarray, swing_u: np.ndarray, step_v: float) -> None:
    """While a foot probes (more the deeper it is) or found nothing, the body shifts up to
    ``retreat`` away from it: the feet on the ground (and in the air) move toward it in
    the body frame by the same amount; a probing or missing foot keeps its own offset
    (moving it would take it out of its reach)."""
    fixed = ts.searching | (ts.missing & tp.stop_on_missing)
    if not any_set(fixed) and not any_set(ts.shift) and not any_set(ts.offset.ravel()):
        return                   # (most ticks: nobody probes, no lean-away to undo)
    target = np.zeros(2)
    away = legs & fixed
    if tp.retreat > 0.0 and any_set(away):
        for i in np.flatnonzero(away):
            d = neutral_xy[i]
            n = float(np.hypot(d[0], d[1]))
            if n > 0.0:
                w = 1.0 if ts.missing[i] else min(1.0, max(0.0, -ts.dz[i]) / tp.reach)
                target += w * d / n
        n = float(np.hypot(target[0], target[1]))
        if n > 1.0:
            target /= n
        target *= tp.retreat
    err = target - ts.shift
    e = float(np.hypot(err[0], err[1]))
    if e > 0.0:                  # (none while nobody probes and the shift is back)
        if e > step_v:
            err *= step_v / e
        ts.shift += err
        carried = legs & ~fixed
        ts.offset[carried] += err                     # a rigid move of the body
    # a swinging foot carrying an offset left from a search drifts to the shared one
    free = legs & (swing_u >= 0.0) & ~ts.landed & ~fixed
    if any_set(free):
        d = ts.shift - ts.offset[free]
        if any_set(d.ravel()):                        # (none once they share it)
            gap = np.hypot(d[:, 0], d[:, 1])
            far = gap > step_v
            d[far] *= (step_v / gap[far])[:, None]
            ts.offset[free] += d


def _clip(x: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """``np.clip(x, lo, hi)``, the same numbers at a fifth of its cost (numpy < 1.25)."""
    return np.minimum(np.maximum(x, lo), hi)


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


def _search(tp: TouchdownConfig, ts: TouchdownState, i: int, legs: np.ndarray,
            swing_u: np.ndarray, foot: np.ndarray, nominal_z: float, step_v: float,
            dt: float, reach_ok: Optional[Callable[[int, np.ndarray], bool]]) -> None:
    """Lower searching foot ``i`` by ``step_v`` (its ``dt`` at ``search_speed``). Where the leg cannot go (``reach`` below
    the stance plane, or ``reach_ok`` says no) the body is lowered instead (all feet on
    the ground shorten their legs: a pure translation, never a tilt toward the foot);
    deeper than ``max_depth`` below the feet on the ground, or with no body travel
    left for ``limit_wait`` s, the foot is ``missing``."""
    dz = ts.dz
    ground = legs & ~ts.searching & ~ts.missing & ((swing_u < 0.0) | ts.landed)
    want = max(dz[i] - step_v, -tp.reach)
    if reach_ok is not None and want < dz[i]:
        p = np.array([foot[0] + ts.offset[i, 0], foot[1] + ts.offset[i, 1], foot[2] + want])
        if not reach_ok(i, p):
            want = dz[i]                              # the leg cannot go lower here
    lower = step_v - (dz[i] - want)                   # what the foot could not do ...
    dz[i] = want
    if lower > 1e-12:
        if ground.any() and float(dz[ground].max()) + lower <= tp.max_rise:
            dz[ground] += lower                       # ... the body does: it goes down
        else:
            # no travel left: nothing within reach -- once the foot has waited there
            # ``limit_wait`` (the robot still, the gait paused): the last millimetre
            # often comes as the body settles onto the feet that just went down (the
            # front foot over the crest of ridge-0/-30 touched 20 ms after its stop)
            ts.limit_t[i] += dt
            if ts.limit_t[i] >= tp.limit_wait - 1e-9:
                ts.searching[i] = False
                ts.missing[i] = True
            return
    ts.limit_t[i] = 0.0
    ref = float(dz[ground].mean()) if ground.any() else 0.0
    if (foot[2] - nominal_z) + dz[i] - ref <= -tp.max_depth:
        ts.searching[i] = False                       # nothing there: a roof edge, a hole
        ts.missing[i] = True
