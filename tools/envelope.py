"""The rated envelope, measured: ``hexapod experiment envelope`` (issue 11, item 2).

Sweeps roof pitch x walking direction x gait (x arm) on ``pitch-N/12`` roofs (3.0 m
along the slope x 2.0 m across, mu 0.8) and runs the unchanged controller on the
MuJoCo HAL for every cell and seed, like the other experiments (``experiments.py``).

Directions (roof-plane coordinates: x across to the right seen facing up the roof, u up
the slope from the eave):

* ``up`` (0, +1), ``down`` (0, -1), ``across-left`` (-1, 0) and ``across-right``
  (+1, 0) along the contour, ``diag-up`` (+1, +1)/sqrt2 (up and to the right),
  ``diag-down`` (+1, -1)/sqrt2 (down and to the right); left and right are mirror
  images of each other for the symmetric robot, so one diagonal each way is enough;
* ``turn``: turning in place (one full turn, counter-clockwise seen from above);
* ``stand``: standing still ``stand_time`` s (60) with the controller active.

How a direction is walked (``walk``):

* ``heading`` (default, what an operator does): the robot starts with its heading
  (yaw about the roof normal) pointing in the direction and is commanded straight
  ahead (body +y) at ``speed``;
* ``body``: the robot starts facing up the roof and is commanded the twist
  (vx, vy) = speed x direction in the body frame (walking sideways / backwards).

How a run ends: a walk ends when the body has made ``distance`` (1.0 m) good along the
direction in the roof plane (then a zero command and ``SETTLE`` s to come to rest), or
after ``time_factor`` (4) x distance / speed (not reached: a failure; the wave gait
walks slower than commanded); a turn when the body
heading about the roof normal has turned a full 360 deg (or after ``time_factor`` x
the nominal time); a stand after ``stand_time``. A run is cut short when the robot
falls, or ``AFTER_STOP`` s after a latched fault / sitting down / disarm (long enough
to see whether the stop slides). Start poses: every path is centred on the roof's
centre (x 0, u 1.5 m), so it fits the roof (a body 0.45 m from every edge at both
ends; ``start_pose`` checks this), a turn and a stand happen at the centre facing up.

Per run (all from simulator ground truth, never from the controller's estimate):

* ``success``: reached the distance / finished the turn / stood the time, without a
  fall, with no fault at all (any supervisor fault is a failure of the cell) and
  without sliding: a run whose body ended more than ``SLIDE_LIMIT`` (50 mm) further
  down the roof than the walk asked for (``creep_downhill_mm``: across, diagonal,
  turn, stand) is ``slid``, not ``ok`` -- on a 3 m roof a robot that loses 50 mm per
  metre or per turn reaches the eave within tens of metres of inspection path (before
  this check a full turn on 6/12 counted as a success after sliding 0.5 m);
* ``distance_made_good_m``: body displacement from the start of walking along the
  direction in the roof plane; ``turned_deg`` (turn);
* ``slip_mm``: per foot, the motion of the foot's contact point while the foot is in
  stance (the gait's stance flag and the simulated touch sensor both say so). Each tick
  the material point of the foot that touches the roof is followed with the foot's
  (tibia's) rigid-body motion to the next tick; its displacement tangential to the roof
  is the slip of that tick (rolling of the foot sphere is not slip). ``slip_mm`` sums,
  per stance phase, the length of the net (vector sum) slip of the phase (vibration
  in place does not add up); ``slip_path_mm`` sums the per-tick lengths (an upper
  bound), ``slip_touchdown_mm`` the part of that in the first ``TOUCHDOWN_TICKS``
  ticks of each stance phase (the foot landing with some speed: a skid at touch-down
  rather than a slide under load). ``slip_per_m`` = slip_mm / distance made good (walks of at least 0.1 m);
  ``slip_max_per_m`` / ``slip_mean_per_m`` the worst foot / the mean over feet;
* ``creep_downhill_mm``: body displacement down the slope that the walk did not ask
  for: the part of the displacement off the walking direction, projected down the
  slope (across and diagonal walks: sliding down; up / down walks: 0 by definition,
  their stance slip says whether they slide; the table and picture leave them blank);
  turn and stand also ``creep_downhill_settled_mm``, the body's downhill motion from
  ``CREEP_SETTLE`` (5) s after ready to the end (without the first posture
  correction, which tilts the body over its feet and so moves it a few cm), and stand
  ``feet_downhill_mm``, the mean downhill motion of the feet (the support sliding);
  turn and stand: the whole body displacement down the slope; ``creep_mm`` the length
  of the off-path (turn, stand: whole) displacement;
* ``margin_min_mm``: minimum McGhee-Frank stability margin from the true foot positions
  of the gait's stance legs and the true CoG (as ``sim_runs``), while on the feet;
* ``faults`` (names, in order of appearance), ``actions`` (supervisor actions:
  name, start time, faults), ``fell``;
* ``ridge_increase_mm``: the largest increase of the distance to the ridge (the body
  moving down the slope) while a supervisor action (``TickOutput.action`` other than
  "none") was active, measured from where the body was when that action started
  (the issue's "no supervisor action increases the distance to the ridge by more than
  10 mm"); 0 with no action; None on a level roof.

Per cell (pitch, direction, gait, arm): success rate, outcome counts, faults with the
number of runs they appeared in, and means / worst values of the metrics above.
"""
import dataclasses
import math
import sys
import time
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

import numpy as np

DIRECTIONS: Dict[str, Optional[Tuple[float, float]]] = {
    "up": (0.0, 1.0),
    "down": (0.0, -1.0),
    "across-left": (-1.0, 0.0),
    "across-right": (1.0, 0.0),
    "diag-up": (math.sqrt(0.5), math.sqrt(0.5)),
    "diag-down": (math.sqrt(0.5), -math.sqrt(0.5)),
    "turn": None,
    "stand": None,
}
DEFAULT_DIRECTIONS = tuple(DIRECTIONS)
DEFAULT_PITCHES = tuple(range(0, 9))
GAITS = ("tripod", "ripple", "wave")
WALKS = ("heading", "body")
CENTRE_U = 1.5           # m up the slope from the eave: the roof's centre (3.0 m roof)
EDGE_MARGIN = 0.45       # m: the body centre stays this far from every roof edge
SETTLE = 2.0             # s after the goal with a zero command
AFTER_STOP = 8.0         # s observed after a latched fault / sit / disarm before stopping
MIN_WALK_FOR_RATE = 0.1  # m: slip per metre only for runs that made this much good
CREEP_SETTLE = 5.0       # s after ready: ``creep_downhill_settled_mm`` starts here
TOUCHDOWN_TICKS = 3      # slip in the first ticks of a stance phase: ``slip_touchdown_mm``
SLIDE_LIMIT = 50.0       # mm: more unasked downhill travel in a run than this: ``slid``
Progress = Optional[Callable[[str], None]]


@dataclasses.dataclass(frozen=True)
class Case:
    """One cell of the grid (the trials differ only by seed)."""

    pitch: float            # N of N/12
    direction: str
    gait: str
    arm: str
    walk: str = "heading"

    @property
    def name(self) -> str:
        return "pitch-%g/12 %s %s %s" % (self.pitch, self.direction, self.gait, self.arm)


# ------------------------------------------------------------------ geometry

def roof_axes(angle: float) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """World unit vectors of a roof rising along +y at ``angle``: across (x), up the
    slope (u) and the roof normal."""
    ca, sa = math.cos(angle), math.sin(angle)
    return np.array([1.0, 0.0, 0.0]), np.array([0.0, ca, sa]), np.array([0.0, -sa, ca])


def start_pose(terrain: Any, direction: str, distance: float, walk: str) -> Tuple[
        float, float, float]:
    """(x, y, yaw) of the start: the path centred on the roof's centre (module doc)."""
    angle = terrain.segments[0].angle
    length = float(terrain.params["length"])
    half_w = 0.5 * (terrain.x_range[1] - terrain.x_range[0])
    d = DIRECTIONS[direction]
    dx, du = (0.0, 0.0) if d is None else d
    x0, u0 = -0.5 * distance * dx, CENTRE_U - 0.5 * distance * du
    for x, u in ((x0, u0), (x0 + distance * dx, u0 + distance * du)):
        if abs(x) > half_w - EDGE_MARGIN or not EDGE_MARGIN <= u <= length - EDGE_MARGIN:
            raise ValueError("direction %s: a %.2f m path does not fit the %.1f x %.1f m roof "
                             "with %.2f m to every edge" % (direction, distance, length,
                                                            2 * half_w, EDGE_MARGIN))
    yaw = math.atan2(-dx, du) if d is not None and walk == "heading" else 0.0
    return x0, u0 * math.cos(angle), yaw


def command_for(direction: str, walk: str, speed: float, yaw_rate: float) -> Tuple[
        float, float, float]:
    """(vx, vy, yaw_rate) of the walk: body frame (module doc)."""
    d = DIRECTIONS[direction]
    if direction == "turn":
        return 0.0, 0.0, yaw_rate
    if d is None:
        return 0.0, 0.0, 0.0
    if walk == "heading":
        return 0.0, speed, 0.0
    return speed * d[0], speed * d[1], 0.0


def make_scene(pitch: float, direction: str, distance: float, walk: str,
               friction: float) -> Any:
    from hexapod.sim_hal import make_terrain
    ter = make_terrain("pitch-%g/12" % pitch, friction=friction)
    return dataclasses.replace(ter, start=start_pose(ter, direction, distance, walk))


# ------------------------------------------------------------------ one run

class _Slip:
    """Stance slip of each foot (module doc): per tick, the foot's contact material point
    followed with the tibia's rigid motion; tangential displacement summed."""

    def __init__(self, normal: np.ndarray):
        self.n = normal
        self.local: Optional[np.ndarray] = None      # (6, 3) contact point, tibia frame
        self._cp = np.zeros((6, 3))                  # the same points, world
        self.active = np.zeros(6, bool)
        self.phase = np.zeros((6, 3))                # net slip vector of the current phase
        self.net = np.zeros(6)
        self.path = np.zeros(6)
        self.ticks = np.zeros(6, int)                # ticks since the phase began
        self.touchdown = np.zeros(6)                 # path slip of the first ticks

    def update(self, truth: Any, stance: np.ndarray) -> None:
        x, rot = truth.foot_frames()
        cp = truth.foot_contact_points()
        if self.local is not None:
            moved = x + np.einsum("kij,kj->ki", rot, self.local) - self._cp
            tang = moved - np.outer(moved @ self.n, self.n)
            keep = self.active & stance
            self.phase[keep] += tang[keep]
            step = np.linalg.norm(tang, axis=1)
            self.path[keep] += step[keep]
            early = keep & (self.ticks <= TOUCHDOWN_TICKS)
            self.touchdown[early] += step[early]
        ended = self.active & ~stance
        self.net[ended] += np.linalg.norm(self.phase[ended], axis=1)
        self.phase[ended] = 0.0
        self.ticks = np.where(stance, self.ticks + 1, 0)
        self.active = stance.copy()
        self._cp = cp
        self.local = np.einsum("kji,kj->ki", rot, cp - x)

    def close(self) -> None:
        self.net += np.linalg.norm(self.phase, axis=1)
        self.phase[:] = 0.0


class _Actions:
    """Supervisor actions and the downhill motion of the body while each one is active."""

    def __init__(self):
        self.events: List[Dict[str, Any]] = []
        self.current = "none"
        self.u0 = 0.0
        self.worst = 0.0

    def update(self, t: float, action: str, faults: Sequence[str], u: float) -> None:
        if action != self.current and action != "none":
            self.u0 = u if self.current == "none" else self.u0
            if len(self.events) < 20:
                self.events.append({"t": round(t, 3), "action": action, "faults": list(faults)})
        self.current = action
        if action != "none":
            self.worst = max(self.worst, self.u0 - u)


class _EnvelopeRun:
    """The command source and per-tick bookkeeping of one envelope run."""

    def __init__(self, sim: Any, case: Case, command: Tuple[float, float, float],
                 limits: Dict[str, float]):
        self.sim, self.case, self.command, self.limits = sim, case, command, limits
        angle = sim.terrain.segments[0].angle
        self.ex, self.eu, self.en = roof_axes(angle)
        d = DIRECTIONS[case.direction]
        self.dir3 = None if d is None else d[0] * self.ex + d[1] * self.eu
        self.hc: Any = None
        self.rl: Any = None
        self.slip = _Slip(self.en)
        self.actions = _Actions()
        self.faults: List[str] = []
        self.states: Dict[str, int] = {}
        self.margins: List[float] = []
        self.p0: Optional[np.ndarray] = None
        self.feet0: Optional[np.ndarray] = None
        self.p_settled: Optional[np.ndarray] = None
        self.t0 = math.nan                           # HAL time the robot was ready
        self.goal_t: Optional[float] = None
        self.stop_t: Optional[float] = None
        self.heading0 = 0.0
        self.turned = 0.0
        self.prev_heading = 0.0
        self.fell = False
        self.t_last = 0.0

    def source(self, t_ready: float) -> Any:
        from hexapod.firmware_py.commands import Command
        if self.goal_t is not None or self.case.direction == "stand":
            return Command(t=0.0)
        vx, vy, wz = self.command
        return Command(vx=vx, vy=vy, yaw_rate=wz, t=0.0)

    def heading(self) -> float:
        yb = self.sim.truth.body_rotation()[:, 1]
        return math.atan2(-float(yb @ self.ex), float(yb @ self.eu))

    def _on_ready(self, now: float) -> None:
        self.t0 = now
        self.p0 = self.sim.truth.body_position()
        self.feet0 = self.sim.truth.foot_contact_points()
        self.prev_heading = self.heading()

    def _goal(self, now: float, pos: np.ndarray) -> bool:
        if self.dir3 is not None:
            return float((pos - self.p0) @ self.dir3) >= self.limits["distance"]
        if self.case.direction == "turn":
            return abs(self.turned) >= 2 * math.pi
        return now - self.t0 >= self.limits["stand_time"]

    def _track(self, now: float, rec: Any) -> None:
        from hexapod.firmware_py import stability
        from hexapod.firmware_py.modes import ON_FEET
        truth = self.sim.truth
        stance = np.asarray(rec.stance, bool) & truth.foot_contacts()
        self.slip.update(truth, stance)
        h = self.heading()
        self.turned += (h - self.prev_heading + math.pi) % (2 * math.pi) - math.pi
        self.prev_heading = h
        if self.p_settled is None and now - self.t0 >= CREEP_SETTLE:
            self.p_settled = truth.body_position()
        if rec.state in ON_FEET:
            self.margins.append(stability.stability_margin(
                truth.foot_positions(), rec.stance, np.eye(3), truth.cog()))

    def tick(self, now: float, dt: float) -> bool:
        from hexapod.firmware_py import controller as ctl
        hc, sim = self.hc, self.sim
        rec = hc.tick(now, dt)
        self.t_last = now
        self.states[rec.state] = self.states.get(rec.state, 0) + 1
        self.faults.extend(f for f in rec.faults if f not in self.faults)
        pos = sim.truth.body_position()
        self.actions.update(now, rec.action, rec.faults, float(pos @ self.eu))
        if sim.truth.fallen():
            self.fell = True
            return False
        if hc.t_ready is None:
            return not (hc.state.sup.latched or now > self.limits["arm_timeout"])
        if self.p0 is None:
            self._on_ready(now)
        self._track(now, rec)
        stopped = bool(hc.state.sup.latched) or rec.state in (ctl.SITTING, ctl.DISARMED)
        if stopped and self.stop_t is None:
            self.stop_t = now
        if self.stop_t is not None:
            return now - self.stop_t < AFTER_STOP
        if self.goal_t is None and self._goal(now, pos):
            self.goal_t = now
        if self.goal_t is not None:
            return now - self.goal_t < SETTLE
        return now - self.t0 < self.limits["timeout"]


def _feet_downhill(run: "_EnvelopeRun", level: bool) -> Optional[float]:
    """Stand: mean downhill displacement of the feet's contact points (the support
    sliding), mm; None for the other directions, a level roof or a fall."""
    if level or run.case.direction != "stand" or run.feet0 is None or run.fell:
        return None
    d = run.sim.truth.foot_contact_points() - run.feet0
    return round(-float(np.mean(d @ run.eu)) * 1e3, 2)


def _run_metrics(run: _EnvelopeRun, pitch: float) -> Dict[str, Any]:
    """The per-run summary (module doc) from a finished ``_EnvelopeRun``."""
    truth = run.sim.truth
    run.slip.close()
    p1 = truth.body_position()
    d = np.zeros(3) if run.p0 is None else p1 - run.p0
    d = d - (d @ run.en) * run.en                    # in the roof plane
    along = None if run.dir3 is None else float(d @ run.dir3)
    off = d if run.dir3 is None or along is None else d - along * run.dir3
    walked = 0.0 if along is None else along
    net, path = run.slip.net * 1e3, run.slip.path * 1e3
    rate = along is not None and walked >= MIN_WALK_FOR_RATE
    margins = [m for m in run.margins if math.isfinite(m)]
    level = pitch == 0
    return {
        "distance_made_good_m": None if along is None else round(along, 4),
        "turned_deg": round(math.degrees(run.turned), 1),
        "walk_time_s": None if run.p0 is None else round(run.t_last - run.t0, 3),
        "reached": run.goal_t is not None,
        "goal_time_s": None if run.goal_t is None else round(run.goal_t - run.t0, 3),
        "slip_mm": [round(float(v), 2) for v in net],
        "slip_path_mm": [round(float(v), 2) for v in path],
        "slip_touchdown_mm": [round(float(v) * 1e3, 2) for v in run.slip.touchdown],
        "slip_max_mm": round(float(net.max()), 2),
        "slip_max_per_m": round(float(net.max()) / walked, 2) if rate else None,
        "slip_mean_per_m": round(float(net.mean()) / walked, 2) if rate else None,
        "creep_downhill_mm": None if level else round(-float(off @ run.eu) * 1e3, 2),
        "creep_mm": round(float(np.linalg.norm(off)) * 1e3, 2),
        "creep_downhill_settled_mm": None if level or run.p_settled is None
        or run.dir3 is not None else round(-float((p1 - run.p_settled) @ run.eu) * 1e3, 2),
        "feet_downhill_mm": _feet_downhill(run, level),
        "slip_touchdown_max_per_m": round(float(run.slip.touchdown.max()) * 1e3 / walked, 2)
        if rate else None,
        "margin_min_mm": round(min(margins) * 1e3, 1) if margins else None,
        "margin_mean_mm": round(float(np.mean(margins)) * 1e3, 1) if margins else None,
        "ridge_increase_mm": None if level else round(run.actions.worst * 1e3, 2),
        "actions": run.actions.events,
    }


def run_case(cfg, case: Case, seed: int, distance: float = 1.0, speed: float = 0.1,
             yaw_rate_dps: float = 20.0, stand_time: float = 60.0, friction: float = 0.8,
             time_factor: float = 4.0, realism: bool = True) -> Dict[str, Any]:
    """One envelope run (module doc); a JSON-ready dict."""
    from hexapod.firmware_py import controller as ctl
    from hexapod.firmware_py.service import loop as floop
    from hexapod.sim_hal import SimHal
    from hexapod.tools.experiments import ARMS
    terrain = make_scene(case.pitch, case.direction, distance, case.walk, friction)
    wz = math.radians(yaw_rate_dps)
    command = command_for(case.direction, case.walk, speed, wz)
    nominal = {"turn": 2 * math.pi / wz if wz > 0 else 0.0, "stand": stand_time}.get(
        case.direction, distance / speed if speed > 0 else 0.0)
    limits = {"distance": distance, "stand_time": stand_time, "arm_timeout": 30.0,
              "timeout": stand_time + 1.0 if case.direction == "stand"
              else time_factor * nominal}
    sim = SimHal(cfg, terrain=terrain, seed=seed, realism=realism, initial="standing")
    run = _EnvelopeRun(sim, case, command, limits)
    arm = ARMS[case.arm]
    run.hc = floop.HalController(sim.hal, cfg, run.source, controller=arm["controller"],
                                 swing=arm["swing"], gait_kind=case.gait)
    run.rl = floop.RateLoop(sim.hal.clock, cfg.dt)
    wall0 = time.perf_counter()
    run.rl.run(run.tick)
    wall = time.perf_counter() - wall0
    fell = run.fell or bool(sim.truth.off_platform())
    out: Dict[str, Any] = {
        "pitch": case.pitch, "direction": case.direction, "gait": case.gait, "arm": case.arm,
        "walk": case.walk, "seed": seed, "terrain": terrain.name,
        "start": [round(float(v), 4) for v in terrain.start],
        "command": [round(v, 4) for v in command]}
    out.update(_run_metrics(run, case.pitch))
    stopped = run.stop_t is not None or run.hc.state.mode in (ctl.SITTING, ctl.DISARMED)
    out.update(fell=fell, faults=run.faults, final_state=run.hc.state.mode,
               states_ticks=run.states, wall_s=round(wall, 2))
    out["outcome"] = outcome(fell, stopped, bool(run.faults), out["reached"],
                             out.get("creep_downhill_mm"))
    out["success"] = out["outcome"] == "ok"
    sim.close()
    return out


def outcome(fell: bool, stopped: bool, faulted: bool, reached: bool,
            creep_downhill_mm: Optional[float]) -> str:
    """The run's outcome (``OUTCOMES``, module doc), the worst that applies: ``fell``,
    ``faulted`` (stopped by a latched fault, sat down, disarmed), ``fault`` (a transient
    fault), ``short`` (the distance / turn / time not made), ``slid`` (made it, but more
    than ``SLIDE_LIMIT`` down the roof), else ``ok``."""
    if fell:
        return "fell"
    if stopped:
        return "faulted"
    if faulted:
        return "fault"
    if not reached:
        return "short"
    if creep_downhill_mm is not None and creep_downhill_mm > SLIDE_LIMIT:
        return "slid"
    return "ok"


# ------------------------------------------------------------------ the grid

OUTCOMES = ("ok", "slid", "short", "fault", "faulted", "fell")


def _vals(runs: List[Dict[str, Any]], key: str) -> List[float]:
    return [float(r[key]) for r in runs if r.get(key) is not None]


def _agg(xs: List[float], how: str, nd: int = 2) -> Optional[float]:
    if not xs:
        return None
    v = {"mean": float(np.mean(xs)), "max": max(xs), "min": min(xs)}[how]
    return round(v, nd)


def aggregate(runs: List[Dict[str, Any]]) -> Dict[str, Any]:
    """Statistics of the trials of one cell (module doc). The metrics are over the runs
    that got onto their feet (``stood``): a run refused at arming has no walk."""
    n = len(runs)
    faults: Dict[str, int] = {}
    for r in runs:
        for f in r.get("faults") or []:
            faults[f] = faults.get(f, 0) + 1
    ok = sum(1 for r in runs if r.get("success"))
    stood = [r for r in runs if r.get("walk_time_s") is not None]

    def stat(key: str, how: str, nd: int = 2) -> Optional[float]:
        return _agg(_vals(stood, key), how, nd)

    return {
        "trials": n, "successes": ok, "success_rate": round(ok / n, 4) if n else None,
        "outcomes": {o: sum(1 for r in runs if r.get("outcome") == o) for o in OUTCOMES},
        "stood": len(stood),
        "falls": sum(1 for r in runs if r.get("fell")),
        "faults": faults,
        "distance_mean_m": stat("distance_made_good_m", "mean", 3),
        "distance_min_m": stat("distance_made_good_m", "min", 3),
        "turned_min_deg": stat("turned_deg", "min", 1),
        "slip_max_per_m": stat("slip_max_per_m", "max"),
        "slip_max_per_m_mean": stat("slip_max_per_m", "mean"),
        "slip_mean_per_m": stat("slip_mean_per_m", "mean"),
        "slip_touchdown_max_per_m_mean": stat("slip_touchdown_max_per_m", "mean"),
        "slip_max_mm": stat("slip_max_mm", "max"),
        "slip_max_mm_mean": stat("slip_max_mm", "mean"),
        "creep_downhill_max_mm": stat("creep_downhill_mm", "max"),
        "creep_downhill_mean_mm": stat("creep_downhill_mm", "mean"),
        "creep_downhill_settled_max_mm": stat("creep_downhill_settled_mm", "max"),
        "feet_downhill_max_mm": stat("feet_downhill_mm", "max"),
        "creep_max_mm": stat("creep_mm", "max"),
        "margin_min_mm": stat("margin_min_mm", "mean", 1),
        "margin_worst_mm": stat("margin_min_mm", "min", 1),
        "ridge_increase_max_mm": stat("ridge_increase_mm", "max"),
        "wall_s": round(sum(float(r.get("wall_s") or 0.0) for r in runs), 1),
    }


def reaggregate(result: Dict[str, Any]) -> Dict[str, Any]:
    """The cells of a saved result recomputed from its runs with this code's
    ``aggregate`` (the runs are the measurement; ``--from`` uses this)."""
    cells: Dict[Tuple[Any, ...], List[Dict[str, Any]]] = {}
    order: List[Tuple[Any, ...]] = []
    for r in result["runs"]:
        if r is None:
            continue
        key = (float(r["pitch"]), r["direction"], r["gait"], r["arm"], r.get("walk", "heading"))
        if key not in cells:
            cells[key] = []
            order.append(key)
        cells[key].append(r)
    out = dict(result)
    out["results"] = [dict(dataclasses.asdict(Case(*key)), **aggregate(cells[key]))
                      for key in order]
    return out


def grid(pitches: Sequence[float], directions: Sequence[str], gaits: Sequence[str],
         arms: Sequence[str], walk: str = "heading") -> List[Case]:
    """The cells, checked: pitches within 0..12/12, known directions, gaits, arms, walks."""
    from hexapod.tools.experiments import check_arms
    check_arms(arms)
    for what, items, known in (("direction", directions, DIRECTIONS), ("gait", gaits, GAITS),
                               ("walk", [walk], WALKS)):
        bad = [x for x in items if x not in known]
        if bad or not items:
            raise ValueError("unknown %s(s) %s (known: %s)" % (
                what, ", ".join(bad) or "(none)", ", ".join(known)))
    for p in pitches:
        if not 0 <= float(p) <= 12:
            raise ValueError("pitch %g/12 outside 0..12/12" % float(p))
    return [Case(float(p), d, g, a, walk) for g in gaits for a in arms for d in directions
            for p in pitches]


def envelope(cfg, pitches: Sequence[float] = DEFAULT_PITCHES,
             directions: Sequence[str] = DEFAULT_DIRECTIONS, gaits: Sequence[str] = ("tripod",),
             arms: Sequence[str] = ("ours",), trials: int = 5, seed: int = 0,
             walk: str = "heading", distance: float = 1.0, speed: float = 0.1,
             yaw_rate_dps: float = 20.0, stand_time: float = 60.0, friction: float = 0.8,
             jobs: int = 1, out: Optional[str] = None, progress: Progress = None,
             runner: Optional[Callable[..., Dict[str, Any]]] = None) -> Dict[str, Any]:
    """Run every cell x trial; the JSON-ready result (``out`` rewritten after every run)."""
    from hexapod.tools import experiments as ex
    if trials < 1:
        raise ValueError("trials must be >= 1, got %d" % trials)
    if not distance > 0 or not speed > 0 or not yaw_rate_dps > 0 or not stand_time > 0:
        raise ValueError("distance, speed, yaw rate and stand time must be > 0")
    cases = grid(pitches, directions, gaits, arms, walk)
    from hexapod.sim_hal import make_terrain
    for d in directions:             # the path must fit the roof: one clear message up front
        start_pose(make_terrain("pitch-0/12"), d, distance, walk)
    params = dict(distance=distance, speed=speed, yaw_rate_dps=yaw_rate_dps,
                  stand_time=stand_time, friction=friction)
    result: Dict[str, Any] = {
        "experiment": "envelope", "issue": 11, "trials": trials,
        "seeds": [seed + k for k in range(trials)], "pitches_n12": [float(p) for p in pitches],
        "directions": list(directions), "gaits": list(gaits),
        "arms": {a: ex.ARMS[a] for a in arms}, "walk": walk, "params": params,
        "machine": ex.machine(), "config": cfg.source, "sim": ex._sim_summary(cfg),
        "definitions": __doc__, "complete": False, "runs": [], "results": []}
    keys = [(c, k) for c in cases for k in range(trials)]
    fn = runner or run_case
    tasks = [(fn, (cfg, c, seed + k), params) for c, k in keys]
    rows: List[Optional[Dict[str, Any]]] = [None] * len(tasks)
    t0 = time.perf_counter()
    count = [0]

    def done(i: int, r: Dict[str, Any]) -> None:
        count[0] += 1
        rows[i] = r
        result["runs"] = [x for x in rows if x is not None]
        if progress is not None:
            progress(_progress_line(count[0], len(tasks), keys[i][0], r,
                                    time.perf_counter() - t0))
        if out:
            result["wall_s"] = round(time.perf_counter() - t0, 1)
            ex.write_json_atomic(out, result)

    ex.run_parallel(tasks, jobs, done)
    result["runs"] = rows
    for i, c in enumerate(cases):
        runs = rows[i * trials:(i + 1) * trials]
        result["results"].append(dict(dataclasses.asdict(c), **aggregate(runs)))  # type: ignore
    result.update(wall_s=round(time.perf_counter() - t0, 1), jobs=jobs, complete=True)
    if out:
        ex.write_json_atomic(out, result)
    return result


def _progress_line(k: int, n: int, case: Case, r: Dict[str, Any], elapsed: float) -> str:
    width = 20
    fill = int(round(width * k / n))
    eta = elapsed / k * (n - k)
    slip = r.get("slip_max_per_m")
    what = ("%5.2f m" % r["distance_made_good_m"] if r.get("distance_made_good_m") is not None
            else "%4.0f deg" % r.get("turned_deg", 0.0) if case.direction == "turn"
            else "creep %.1f mm" % (r.get("creep_mm") or 0.0))
    return "[%s%s] %3d/%d %-34s seed %d: %-7s %s slip %s%s  (%.1f s; eta %.0f s)" % (
        "#" * fill, "." * (width - fill), k, n, case.name, r["seed"], r["outcome"], what,
        "-" if slip is None else "%.1f mm/m" % slip,
        "  faults " + ",".join(r["faults"]) if r.get("faults") else "",
        float(r.get("wall_s") or 0.0), eta)


def print_progress(line: str) -> None:
    print(line, file=sys.stderr, flush=True)
