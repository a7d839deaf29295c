"""Run the real controller on the MuJoCo HAL and measure it (workstation tool).

``run_walk(cfg, terrain, ...)`` is what ``hexapod sim``, ``hexapod bench sim``
and ``hexapod experiment`` use: it builds a ``SimHal``, runs the unchanged
controller (``firmware_py.service.loop.HalController`` on ``RateLoop``: arm, calibrate
the gyro, stand up, walk with a constant command), records ground truth every
tick and returns a JSON-ready summary.

Metrics (all from simulator ground truth unless named ``_est``):

* ``distance_made_good_m`` -- body displacement from the start of walking to
  the end, along the walking direction in the roof plane (for a roof rising
  along +y: sqrt(dy^2 + dz^2), signed by dy); ``forward_progress_m`` is the
  horizontal part.
* ``margin_mm`` -- McGhee-Frank stability margin during walking: true foot
  positions of the feet the gait has in stance, true whole-robot CoG, projected
  along world gravity (min, mean); ``margin_est_mm`` the controller's own.
* ``pitch_deg`` / ``roll_deg`` -- body attitude extremes while walking.
* ``vertical_accel_mps2`` -- range of the body's vertical acceleration: the
  change of the true body velocity over 0.1 s windows (what an IMU low-passed
  at ~5 Hz would show; the paper does not say how it filtered);
  ``vertical_accel_raw_mps2`` over single 10 ms ticks (foot impacts included).
* ``body_height_mm`` -- range of the body height above the surface below it.
* ``outcome`` -- ``fell`` (body on the roof, tipped, or off the platform),
  ``faulted`` (the supervisor stopped the walk: latched fault, sat or
  disarmed), ``stuck`` (walking but less than ``stuck_ratio`` of the commanded
  distance made good -- "stepping in place" in the paper), else ``ok``.
* ``crossing_time_s`` -- from the start of walking to the body crossing the
  terrain's goal line (the paper's Test 2 crossing time), or None.
"""
import math
import sys
import time
from typing import Any, Callable, Dict, List, Optional, Tuple

import numpy as np

OUTCOMES = ("ok", "stuck", "faulted", "fell")
ACCEL_WINDOW = 0.1   # s: vertical acceleration is the mean over this window (raw: one tick)
SUPPORT_CLEARANCE = 0.005   # m: a stance foot further than this from the surface is no support


def _accel(a: np.ndarray) -> Dict[str, float]:
    return {"min": round(float(a.min()), 3), "max": round(float(a.max()), 3),
            "rms": round(float(np.sqrt(np.mean(a ** 2))), 3)}


def _stats(values: List[float], scale: float = 1.0, nd: int = 3) -> Optional[Dict[str, float]]:
    if not values:
        return None
    a = np.asarray(values, float) * scale
    a = a[np.isfinite(a)]
    if a.size == 0:
        return None
    return {"min": round(float(a.min()), nd), "mean": round(float(a.mean()), nd),
            "max": round(float(a.max()), nd)}


def run_walk(cfg, terrain: Any = "flat", duration: float = 20.0, vx: float = 0.0,
             vy: float = 0.1, yaw_rate: float = 0.0, controller: Optional[str] = None,
             swing: Optional[str] = None, gait_kind: Optional[str] = None, seed: int = 0,
             realism: bool = True, initial: str = "standing", stop_at_goal: bool = True,
             video: Optional[str] = None, fps: int = 30, telemetry: Optional[str] = None,
             progress: Optional[Callable[[str], None]] = None, stuck_ratio: float = 0.25,
             arm_timeout: float = 30.0, sim_overrides: Optional[Dict[str, Any]] = None,
             png: Optional[str] = None,
             footholds: Optional[Callable[[Any], Any]] = None,
             series_dt: Optional[float] = None, feet_truth: bool = False) -> Dict[str, Any]:
    """Walk ``duration`` s of simulated time after the robot is ready; return the summary.

    footholds -- ``f(sim) -> FootholdSource``: the controller's foothold source, built
                 on this run's simulator (e.g. ``foothold_oracle.oracle()``); None: the
                 plane gait.
    series_dt -- also return ``series``: time from the start of walking, true stability
                 margin (mm, None when not walking), pitch, roll (deg), body height above
                 the surface (mm) and body y (m), every ``series_dt`` s (plots).
    feet_truth -- also return ``feet_end`` (where the feet are when the run ends: over
                 the roof platform, on its surface, their clearance) and
                 ``foot_off_roof_ticks`` (ticks while walking with a foot beyond the
                 platform's edge): what tells a clean stop from a foot off the roof."""
    from hexapod.firmware_py import controller as ctl
    from hexapod.firmware_py.service import loop as floop
    from hexapod.sim_hal import SimHal, make_terrain
    from hexapod.sim_hal.metrics import summarize

    if isinstance(terrain, str):
        terrain = make_terrain(terrain)
    sim = SimHal(cfg, terrain=terrain, seed=seed, realism=realism, initial=initial,
                 **(sim_overrides or {}))
    arm = {"controller": controller or cfg.posture.controller,
           "swing": swing or cfg.gait.swing, "gait": gait_kind or cfg.gait.type}
    command = {"vx": vx, "vy": vy, "yaw_rate": yaw_rate}
    writer = None
    if telemetry:
        from hexapod.firmware_py.service.telemetry import TelemetryWriter
        writer = TelemetryWriter(telemetry, header=dict(
            {"config": cfg.source, "terrain": terrain.name, "seed": seed, "realism": realism},
            **arm, command=command, source="sim"))
    run = _WalkRun(sim, terrain, command, duration, stop_at_goal, arm_timeout, progress,
                   writer, sim.video_writer(video, fps=fps, width=640, height=480)
                   if video else None)
    run.feet_truth = feet_truth
    hc = run.hc = floop.HalController(
        sim.hal, cfg, run.source, controller=controller, swing=swing, gait_kind=gait_kind,
        footholds=None if footholds is None else footholds(sim))
    rl = run.rl = floop.RateLoop(sim.hal.clock, cfg.dt)
    wall0 = time.perf_counter()
    try:
        rl.run(run.tick)
    finally:
        run.close()
    wall = time.perf_counter() - wall0
    if png:
        sim.render_png(png)
    base = summarize(run.log, terrain)
    fell = base["fell"] or bool(sim.truth.off_platform())
    out: Dict[str, Any] = dict(
        {"terrain": terrain.name}, **arm, command=command, seed=seed, realism=realism,
        sim_time_s=base["duration_s"], wall_s=round(wall, 3),
        real_time_factor=round(base["duration_s"] / wall, 2) if wall > 0 else None,
        ready_at_s=None if hc.t_ready is None else round(hc.t_ready, 3),
        final_state=hc.state.mode, states_ticks=run.states, faults=run.faults,
        overruns=rl.stats.overruns, fell=fell)
    stuck = False
    if run.walk["pos"]:
        metrics, stuck = _walk_metrics(run.walk, cfg.dt, vx, vy, run.goal_t, stuck_ratio)
        out.update(metrics)
    else:
        out.update({"walk_time_s": 0.0, "distance_made_good_m": 0.0, "reached_goal": False,
                    "crossing_time_s": None})
    stopped = hc.state.mode in (ctl.SITTING, ctl.DISARMED) or bool(hc.state.sup.latched)
    out["outcome"] = "fell" if fell else "faulted" if stopped else "stuck" if stuck else "ok"
    out["mean_power_w"] = base["mean_power_w"]
    if series_dt:
        out["series"] = _series(run.walk, series_dt)
    if feet_truth:
        out["feet_end"] = _feet_end(sim)
        out["foot_off_roof_ticks"] = run.foot_off_ticks
    for key, value in (("video", video), ("png", png), ("telemetry", telemetry)):
        if value:
            out[key] = value
    sim.close()
    return out


class _WalkRun:
    """One ``run_walk``: the command source, the per-tick ground truth, when to stop."""

    def __init__(self, sim: Any, terrain: Any, command: Dict[str, float], duration: float,
                 stop_at_goal: bool, arm_timeout: float,
                 progress: Optional[Callable[[str], None]], writer: Any, video: Any):
        from hexapod.sim_hal.metrics import TruthLog
        self.sim, self.terrain, self.command = sim, terrain, command
        self.duration, self.stop_at_goal, self.arm_timeout = duration, stop_at_goal, arm_timeout
        self.progress, self.writer, self.video = progress, writer, video
        self.hc: Any = None
        self.rl: Any = None
        self.log = TruthLog()
        self.log.record(sim, force=True)
        self.goal_t: Optional[float] = None
        self.walk: Dict[str, List[Any]] = {
            "t": [], "pos": [], "margin": [], "margin_contact": [], "margin_est": [],
            "pitch": [], "roll": [], "vz": [], "height": []}
        self.walk["margin_series"] = []
        self.feet_truth = False
        self.foot_off_ticks = 0
        self.faults: List[str] = []
        self.states: Dict[str, int] = {}
        self.next_report = 5.0

    def source(self, t_ready: float) -> Any:
        from hexapod.firmware_py.commands import Command
        if self.goal_t is not None:
            return Command(t=0.0)                  # goal reached: stop walking
        return Command(vx=self.command["vx"], vy=self.command["vy"],
                       yaw_rate=self.command["yaw_rate"], t=0.0)

    def _put(self, rec: Any) -> None:
        from hexapod.firmware_py.service.logformat import replay_record
        out = replay_record(rec, self.hc)           # inputs + targets: hexapod replay
        out["truth_pos"] = self.sim.truth.body_position()
        out["truth_angles"] = self.sim.truth.body_angles()
        self.writer.put(out)

    def tick(self, now: float, dt: float) -> bool:
        from hexapod.firmware_py import controller as ctl
        hc, sim = self.hc, self.sim
        rec = hc.tick(now, dt)
        self.log.record(sim)
        if self.video is not None:
            self.video.maybe_capture()
        st = rec.state
        self.states[st] = self.states.get(st, 0) + 1
        self.faults.extend(f for f in rec.faults if f not in self.faults)
        if self.writer is not None:
            self._put(rec)
        if sim.truth.fallen():
            return False
        if hc.t_ready is None:
            return not (hc.state.sup.latched or now - self.rl.stats.t_start > self.arm_timeout)
        t_walk = now - hc.t_ready
        if st == ctl.WALKING or (self.goal_t is None and t_walk > 0):
            pos = _record_walk(self.walk, sim, now, rec, st == ctl.WALKING)
            if self.feet_truth and self.terrain.segments:
                f = sim.truth.foot_positions()
                self.foot_off_ticks += int(not self.terrain._on_platform(f[:, 0], f[:, 1]).all())
            if self.stop_at_goal and self.goal_t is None and pos[1] >= self.terrain.goal_y:
                self.goal_t = now
        if self.progress is not None and t_walk >= self.next_report:
            _report(self.progress, t_walk, st, sim, rec.margin)
            self.next_report += 5.0
        if st == ctl.DISARMED or hc.state.sup.latched and st != ctl.WALKING and t_walk > 1.0:
            return False
        if self.goal_t is not None:
            return now - self.goal_t < 2.0         # let the gait come to rest
        return t_walk < self.duration

    def close(self) -> None:
        if self.video is not None:
            self.video.close()
        if self.writer is not None:
            self.writer.close()


def _report(progress: Callable[[str], None], t_walk: float, state: str, sim: Any,
            margin: float) -> None:
    p = sim.truth.body_position()
    progress("  t=%5.1f s  %-11s body y=%6.3f m  margin %s" % (
        t_walk, state, p[1], ("%.0f mm" % (margin * 1e3)) if math.isfinite(margin) else "-"))


def _record_walk(walk: Dict[str, List[Any]], sim: Any, now: float, rec: Any,
                 walking: bool) -> np.ndarray:
    """One tick of ground truth while walking (margins only in ``walking``); returns the
    body position."""
    from hexapod.firmware_py import stability
    pos = sim.truth.body_position()
    walk["t"].append(now)
    walk["pos"].append(pos)
    walk["vz"].append(float(sim.truth.body_velocity()[2]))
    walk["height"].append(float(sim.truth.height_above_surface()))
    ang = sim.truth.body_angles()
    walk["pitch"].append(math.degrees(ang[0]))
    walk["roll"].append(math.degrees(ang[1]))
    if walking:
        feet_true, cog_true = sim.truth.foot_positions(), sim.truth.cog()
        # the paper's S_m: the support polygon of the legs the gait has in
        # stance (true positions and CoG)
        walk["margin"].append(stability.stability_margin(
            feet_true, rec.stance, np.eye(3), cog_true))
        # the physical one: the feet that are really on the surface, whatever
        # the gait calls them (a "stance" foot hanging over a ridge supports
        # nothing; a foot of the old tripod still down does)
        contact = sim.truth.foot_clearance() < SUPPORT_CLEARANCE
        walk["margin_contact"].append(stability.stability_margin(
            feet_true, contact, np.eye(3), cog_true))
        walk["margin_est"].append(rec.margin)
    walk["margin_series"].append(walk["margin"][-1] if walking else math.nan)
    return pos


FOOT_ON_SURFACE = 0.010   # m: a foot closer than this to the surface under it is "on" it


def _feet_end(sim: Any) -> Dict[str, Any]:
    """Where the six feet are at the end of a run (ground truth)."""
    t = sim.terrain
    f = sim.truth.foot_positions()
    over = t._on_platform(f[:, 0], f[:, 1]) if t.segments else np.ones(6, bool)
    gap = sim.truth.foot_clearance()
    on = over & (gap < FOOT_ON_SURFACE)
    return {"over_roof": int(over.sum()), "on_roof": int(on.sum()),
            "clearance_mm": [round(float(g) * 1e3, 1) for g in gap]}


def _series(walk: Dict[str, List[Any]], every: float) -> Dict[str, List[Any]]:
    """The walk's time series, one sample per ``every`` s (``run_walk(series_dt=...)``)."""
    t = np.asarray(walk["t"], float)
    if t.size == 0:
        return {}
    k = np.searchsorted(t, np.arange(t[0], t[-1] + 1e-9, every))
    k = np.unique(np.clip(k, 0, t.size - 1))

    def col(key: str, scale: float = 1.0, nd: int = 2) -> List[Any]:
        a = np.asarray(walk[key], float)[k] * scale
        return [round(float(v), nd) if math.isfinite(v) else None for v in a]
    pos = np.asarray(walk["pos"], float)[k]
    return {"t_s": [round(float(v - t[0]), 3) for v in t[k]],
            "margin_mm": col("margin_series", 1e3, 1), "pitch_deg": col("pitch"),
            "roll_deg": col("roll"), "height_mm": col("height", 1e3, 1),
            "y_m": [round(float(v), 4) for v in pos[:, 1]]}


def _walk_metrics(walk: Dict[str, List[Any]], dt: float, vx: float, vy: float,
                  goal_t: Optional[float], stuck_ratio: float) -> Tuple[Dict[str, Any], bool]:
    """The walk's summary metrics (module docstring) and whether it was stuck."""
    p = np.array(walk["pos"])
    d = p[-1] - p[0]
    along = math.copysign(math.hypot(d[1], d[2]), d[1]) if (vy != 0 or vx == 0) \
        else math.copysign(math.hypot(d[0], d[2]), d[0])
    t_walk = walk["t"][-1] - walk["t"][0]
    commanded = math.hypot(vx, vy) * t_walk
    vz = np.array(walk["vz"])
    raw = np.diff(vz) / dt if vz.size > 1 else np.zeros(1)
    w = max(1, int(round(ACCEL_WINDOW / dt)))
    acc = (vz[w:] - vz[:-w]) / (w * dt) if vz.size > w else raw
    stuck = commanded > 0.05 and along < stuck_ratio * commanded and goal_t is None
    return {
        "walk_time_s": round(t_walk, 3),
        "distance_made_good_m": round(along, 4),
        "forward_progress_m": round(float(d[1]), 4),
        "lateral_drift_m": round(float(d[0]), 4),
        "commanded_distance_m": round(commanded, 4),
        "margin_mm": _stats(walk["margin"], 1e3, 1),
        "margin_contact_mm": _stats(walk["margin_contact"], 1e3, 1),
        # ticks with fewer than three feet on the surface (no support polygon:
        # not statically stable); left out of margin_contact_mm
        "no_support_ticks": int(sum(1 for m in walk["margin_contact"]
                                    if not math.isfinite(m))),
        "margin_ticks": len(walk["margin_contact"]),
        "margin_est_mm": _stats(walk["margin_est"], 1e3, 1),
        "margin_positive_always": bool(walk["margin"]) and min(walk["margin"]) > 0,
        "pitch_deg": _stats(walk["pitch"], 1.0, 2),
        "roll_deg": _stats(walk["roll"], 1.0, 2),
        "vertical_accel_mps2": _accel(acc),
        "vertical_accel_raw_mps2": _accel(raw),
        "body_height_mm": _stats(walk["height"], 1e3, 1),
        "crossing_time_s": None if goal_t is None else round(goal_t - walk["t"][0], 3),
        "reached_goal": goal_t is not None,
    }, stuck


def print_progress(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


# --------------------------------------------------------------------------- open-loop drivers
# (``hexapod sim --driver stand|tripod`` and ``hexapod bench sim``)

class StandDriver:
    """Holds the standing pose: one full servo update per control tick, reads the IMU."""

    name = "stand"

    def __init__(self, cfg, sim):
        from hexapod.firmware_py import kinematics as kin
        self.hal = sim.hal
        self.q = kin.standing_joint_angles(cfg)
        self.dt = cfg.dt

    def tick(self, t: float) -> None:
        self.hal.imu.read()
        self.hal.servos.write_joint_targets(self.q, self.dt)


class TripodOpenLoop:
    """Open-loop tripod joint trajectory (bench stand-in for the controller).

    Legs 0, 2, 4 and 1, 3, 5 alternate; the coxa sweeps +-``amp`` (stance:
    foot moves backwards, so the body goes forward), the femur lifts by
    ``lift`` in swing. No IK, no feedback.
    """

    name = "open-loop tripod joint trajectory (physics cost only)"

    def __init__(self, cfg, sim, period: float = None, amp_deg: float = 10.0,
                 lift_deg: float = 20.0):
        import numpy as np
        from hexapod.firmware_py import kinematics as kin
        self.np = np
        self.hal = sim.hal
        self.dt = cfg.dt
        self.q0 = kin.standing_joint_angles(cfg)
        self.period = period or cfg.gait.period
        self.amp = math.radians(amp_deg)
        self.lift = math.radians(lift_deg)
        # +coxa swings a right leg's foot forward, a left leg's backward
        self.side = np.array([1.0 if math.cos(leg.yaw) > 0 else -1.0 for leg in cfg.geometry.legs])
        self.group = np.array([0, 1, 0, 1, 0, 1])

    def joints(self, t: float):
        np = self.np
        ph = (t / self.period + 0.5 * self.group) % 1.0
        swing = ph >= 0.5
        s = np.where(swing, (ph - 0.5) * 2.0, ph * 2.0)          # 0..1 within the phase
        fwd = np.where(swing, -1.0 + 2.0 * s, 1.0 - 2.0 * s)     # stance: +1 -> -1
        q = self.q0.copy()
        q[:, 0] += self.side * self.amp * fwd
        q[:, 1] -= np.where(swing, self.lift * np.sin(math.pi * s), 0.0)
        return q

    def tick(self, t: float) -> None:
        self.hal.imu.read()
        self.hal.servos.write_joint_targets(self.joints(t), self.dt)


def run_loop(cfg, sim, driver, duration: float, log=None, video=None, progress=None,
             dt: float = None) -> int:
    """Fixed-rate loop on the HAL clock: driver.tick, record, sleep_until. Returns ticks."""
    clock = sim.hal.clock
    dt = dt or cfg.dt
    t0 = clock.now()
    n = int(round(duration / dt))
    deadline = t0
    next_report = 5.0
    for _k in range(n):
        driver.tick(clock.now())
        deadline += dt
        clock.sleep_until(deadline)
        if log is not None:
            log.record(sim)
        if video is not None:
            video.maybe_capture()
        if progress is not None and clock.now() - t0 >= next_report - 1e-9:
            progress(clock.now() - t0, sim)
            next_report += 5.0
    return n
