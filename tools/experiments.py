"""The paper's two simulation experiments as repeatable tools (workstation side).

``hexapod experiment slopes`` is the paper's Test 1 (ascending roof pitches
2/12, 4/12, 6/12 at 0.1 m/s), ``hexapod experiment transitions`` its Test 2
(ridge, valley and flashing, crossed from a fixed start line to a fixed goal
line). Every run is ``tools.sim_runs.run_walk`` -- the unchanged controller on
the MuJoCo HAL -- and is compared between two *arms*:

* ``ours``     -- fuzzy PD posture control + Bezier swing (the paper's system),
* ``baseline`` -- fixed-gain PD (``posture.baseline``: Kp 0.5, Kd 0.15) +
  semicircle swing (the paper's "default"),
* ``off``      -- no posture control + semicircle swing (optional third arm:
  the paper's prose also calls the default "uncontrolled").

Trials differ only by the simulator seed (IMU noise and gyro bias); trial k
of every case and arm uses seed ``seed + k``, so the arms are paired and a
whole experiment is deterministic given ``seed``.

The foothold source of a run (``transitions(footholds=...)``, ``--footholds``) is an entry
of ``FOOTHOLD_SOURCES`` (``tools/experiment_choices.py``: a factory ``f(sim, cfg) ->
FootholdSource`` and the config arm it needs); the foot sensor model (``feet=``, ``--feet``) is ``clean`` (the simulator's clean
contacts, as ``hexapod sim`` without ``--feet``), ``fsr`` or ``switch``
(``sim_hal/foot_sensors.py``). The generality sweep is ``tools/sweep.py``.

Choices the paper leaves open (written down here and in the output):

* Test 1 distance: the paper walks 3.0 m on a 3.0 m platform. Our roofs
  (``sim_hal/terrain.py``) have start and goal lines 0.45 m from the edges, so
  a run walks at most ``length - 2 margin`` = 2.1 m along the slope; the
  requested ``distance`` is capped to that and the run stops at the goal line
  (a shorter ``distance`` moves the goal line closer to the start).
* Success (both tests): reached the goal line with outcome ``ok`` (no fall,
  no supervisor stop, not stuck) -- the paper's "completed without stability
  failures such as turnover or keep stepping in place".
* Crossing time (Test 2): start of walking at the start line to the body
  crossing the goal line (0.8 m further on, horizontally), averaged over the
  successful trials only.
* Per-(case, arm) statistics: ``margin_mean_mm`` / ``margin_min_mm`` are the
  means over trials of each trial's mean / minimum true stability margin;
  ``margin_worst_mm`` is the minimum over trials. Attitude, vertical
  acceleration and body height are extremes over all trials (min of mins,
  max of maxes). Body pitch on a slope is also given relative to the roof
  plane (world pitch minus the roof angle).
"""
import math
import os
import platform
import sys
import tempfile
import time
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

from hexapod.tools.experiment_choices import (FEET, FOOTHOLD_SOURCES,  # noqa: F401
                                               FOOTHOLDS, FootholdChoice)

ARMS: Dict[str, Dict[str, str]] = {
    "ours": {"controller": "fuzzy", "swing": "bezier"},
    "baseline": {"controller": "baseline", "swing": "semicircle"},
    "off": {"controller": "off", "swing": "semicircle"},
}
DEFAULT_ARMS = ("ours", "baseline")
TRANSITIONS = ("ridge", "ridge-0/-30", "ridge-30/0", "ridge-30/-30", "valley", "flashing")
#: also accepted by --terrains (not in the default list: run on its own, docs/results.md)
EXTRA_TRANSITIONS = ("valley-corner",)
OUTCOMES = ("ok", "stuck", "faulted", "fell")

Runner = Callable[..., Dict[str, Any]]
Progress = Optional[Callable[[str], None]]


# ---------------------------------------------------------------------- helpers

def _mean(xs: Sequence[float]) -> Optional[float]:
    xs = [float(x) for x in xs if x is not None and math.isfinite(float(x))]
    return sum(xs) / len(xs) if xs else None


def _r(x: Optional[float], nd: int = 1) -> Optional[float]:
    return None if x is None else round(float(x), nd)


def _field(runs: List[Dict[str, Any]], key: str, sub: str) -> List[float]:
    out = []
    for r in runs:
        v = r.get(key)
        if isinstance(v, dict) and v.get(sub) is not None:
            out.append(float(v[sub]))
    return out


def _extremes(runs: List[Dict[str, Any]], key: str, nd: int = 2,
              offset: float = 0.0) -> Optional[Dict[str, float]]:
    lo, hi = _field(runs, key, "min"), _field(runs, key, "max")
    if not lo or not hi:
        return None
    return {"min": round(min(lo) - offset, nd), "max": round(max(hi) - offset, nd)}


def success(run: Dict[str, Any]) -> bool:
    """Reached the goal line without falling, a supervisor stop or stepping in place."""
    return run.get("outcome") == "ok" and bool(run.get("reached_goal"))


def aggregate(runs: List[Dict[str, Any]], roof_deg: Optional[float] = None) -> Dict[str, Any]:
    """Statistics of the trials of one (case, arm); see the module docstring."""
    n = len(runs)
    counts = {o: sum(1 for r in runs if r.get("outcome") == o) for o in OUTCOMES}
    ok = [r for r in runs if success(r)]
    dist = [float(r.get("distance_made_good_m") or 0.0) for r in runs]
    cross = [float(r["crossing_time_s"]) for r in ok if r.get("crossing_time_s") is not None]
    mins = _field(runs, "margin_mm", "min")
    out: Dict[str, Any] = {
        "trials": n,
        "successes": len(ok),
        "success_rate": round(len(ok) / n, 4) if n else None,
        "outcomes": counts,
        "not_reached": sum(1 for r in runs if not r.get("reached_goal")),
        "short": sum(1 for r in runs if r.get("outcome") == "ok" and not r.get("reached_goal")),
        "margin_mean_mm": _r(_mean(_field(runs, "margin_mm", "mean"))),
        "margin_min_mm": _r(_mean(mins)),
        "margin_worst_mm": _r(min(mins)) if mins else None,
        # the feet really on the surface (sim_runs: margin_contact_mm, no_support_ticks)
        "contact_margin_min_mm": _r(_mean(_field(runs, "margin_contact_mm", "min"))),
        "contact_margin_worst_mm": _r(min(_field(runs, "margin_contact_mm", "min")))
        if _field(runs, "margin_contact_mm", "min") else None,
        "no_support_fraction": _r(sum(int(r.get("no_support_ticks") or 0) for r in runs)
                                  / max(1, sum(int(r.get("margin_ticks") or 0) for r in runs)),
                                  4),
        "roll_deg": _extremes(runs, "roll_deg"),
        "pitch_deg": _extremes(runs, "pitch_deg"),
        "vertical_accel_mps2": _extremes(runs, "vertical_accel_mps2", 3),
        "vertical_accel_rms_mps2": _r(_mean(_field(runs, "vertical_accel_mps2", "rms")), 3),
        "body_height_mm": _extremes(runs, "body_height_mm", 1),
        "distance_made_good_m": {"mean": round(sum(dist) / n, 4), "min": round(min(dist), 4),
                                 "max": round(max(dist), 4)} if n else None,
        "crossing_time_s": {"mean": round(sum(cross) / len(cross), 3),
                            "min": round(min(cross), 3), "max": round(max(cross), 3),
                            "n": len(cross)} if cross else None,
        "wall_s": round(sum(float(r.get("wall_s") or 0.0) for r in runs), 2),
    }
    if roof_deg is not None:
        out["pitch_rel_roof_deg"] = _extremes(runs, "pitch_deg", 2, offset=roof_deg)
    return out


def write_json_atomic(path: str, obj: Any) -> None:
    """Write JSON to ``path`` via a temporary file in the same folder + os.replace."""
    import json
    folder = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(prefix=".%s." % os.path.basename(path), suffix=".tmp",
                               dir=folder)
    try:
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)          # mkstemp makes it 0600; a normal file instead
        with os.fdopen(fd, "w") as f:
            json.dump(obj, f, indent=2)
            f.write("\n")
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def machine() -> Dict[str, Any]:
    info: Dict[str, Any] = {"cpus": os.cpu_count(), "platform": platform.platform(),
                            "python": platform.python_version(),
                            "processor": platform.processor() or platform.machine()}
    try:
        import mujoco
        info["mujoco"] = mujoco.__version__
    except ImportError:       # pragma: no cover - the sim needs it anyway
        pass
    return info


def check_arms(arms: Sequence[str]) -> List[str]:
    arms = list(arms)
    bad = [a for a in arms if a not in ARMS]
    if bad or not arms:
        raise ValueError("unknown arm(s) %s (known: %s)" % (", ".join(bad) or "(none)",
                                                            ", ".join(ARMS)))
    return arms


# ------------------------------------------------------------------ the engine

_POOL_CTX: Dict[str, Any] = {}


def _pool_run(i: int) -> Any:
    """One run in a worker: the task table was inherited through fork."""
    fn, args, kwargs = _POOL_CTX["tasks"][i]
    return i, fn(*args, **kwargs)


def run_parallel(tasks: List[Any], jobs: int = 1, done: Optional[Callable[[int, Any], None]] = None
                 ) -> List[Any]:
    """Run ``tasks`` ((fn, args, kwargs) each) in ``jobs`` forked processes; results in task
    order whatever ``jobs`` is (every task carries its own seed). ``done(i, result)`` is
    called in the parent as each run finishes (progress, incremental output)."""
    out: List[Any] = [None] * len(tasks)
    if jobs <= 1 or len(tasks) <= 1:
        for i, (fn, a, k) in enumerate(tasks):
            out[i] = fn(*a, **k)
            if done is not None:
                done(i, out[i])
        return out
    import multiprocessing as mp
    _POOL_CTX["tasks"] = tasks
    try:
        ctx = mp.get_context("fork")      # closures (oracle runners) need not pickle
        with ctx.Pool(min(jobs, len(tasks)), maxtasksperchild=8) as pool:
            for i, r in pool.imap_unordered(_pool_run, range(len(tasks))):
                out[i] = r
                if done is not None:
                    done(i, r)
    finally:
        _POOL_CTX.clear()
    return out


def _run_cases(cfg, experiment: str, cases: List[Dict[str, Any]], arms: Sequence[str],
               trials: int, seed: int, runner: Runner, progress: Progress,
               out: Optional[str], meta: Dict[str, Any], jobs: int = 1,
               sim_overrides: Optional[Dict[str, Any]] = None,
               feet: str = "clean") -> Dict[str, Any]:
    """Run every case x arm x trial; return the experiment's JSON-ready result.

    ``out`` (if given) is rewritten atomically after every run with the runs so
    far (``complete: false``), so a crash or Ctrl-C loses at most one run.
    ``jobs`` > 1 runs that many processes; the result does not depend on it.
    """
    if trials < 1:
        raise ValueError("trials must be >= 1, got %d" % trials)
    arms = check_arms(arms)
    cfg, feet_overrides = with_feet(cfg, feet)
    if feet_overrides:
        sim_overrides = dict(sim_overrides or {}, **feet_overrides)
    meta = dict(meta, feet=feet)
    import dataclasses
    result: Dict[str, Any] = dict(meta, experiment=experiment, arms={a: ARMS[a] for a in arms},
                                  trials=trials, seeds=[seed + k for k in range(trials)],
                                  machine=machine(), config=cfg.source,
                                  touchdown=dataclasses.asdict(cfg.touchdown),
                                  sim=_sim_summary(cfg),
                                  complete=False, runs=[], results=[])
    keys = [(case, arm, k) for case in cases for arm in arms for k in range(trials)]
    tasks = [(runner, (cfg, case["terrain"]), dict(
        duration=case["duration"], vx=0.0, vy=case["speed"], yaw_rate=0.0,
        controller=ARMS[arm]["controller"], swing=ARMS[arm]["swing"], seed=seed + k,
        realism=True, stop_at_goal=True,
        **({"sim_overrides": sim_overrides} if sim_overrides else {})))
        for case, arm, k in keys]
    total = len(tasks)
    t0 = time.perf_counter()
    rows: List[Optional[Dict[str, Any]]] = [None] * total
    count = [0]

    def done(i: int, r: Dict[str, Any]) -> None:
        case, arm, k = keys[i]
        s = seed + k
        count[0] += 1
        rows[i] = {
            "case": case["name"], "arm": arm, "trial": k, "seed": s,
            **{key: r.get(key) for key in (
                "outcome", "reached_goal", "crossing_time_s", "distance_made_good_m",
                "walk_time_s", "margin_mm", "margin_contact_mm", "no_support_ticks",
                "margin_ticks", "pitch_deg", "roll_deg",
                "vertical_accel_mps2", "body_height_mm", "faults", "final_state",
                "wall_s", "real_time_factor", "oracle_max_dz_mm") if key in r}}
        result["runs"] = [x for x in rows if x is not None]
        if progress is not None:
            m = r.get("margin_mm") or {}
            progress("[%3d/%d] %s %-10s %-8s seed %d: %-7s %5.2f m%s  margin mean %s mm"
                     "  (%.1f s wall, %.0f s so far)" % (
                         count[0], total, experiment, case["name"], arm, s, r.get("outcome"),
                         float(r.get("distance_made_good_m") or 0.0),
                         "  goal %.1f s" % r["crossing_time_s"]
                         if r.get("crossing_time_s") is not None else "",
                         "%.0f" % m["mean"] if m.get("mean") is not None else "-",
                         float(r.get("wall_s") or 0.0), time.perf_counter() - t0))
        if out:
            result["wall_s"] = round(time.perf_counter() - t0, 1)
            write_json_atomic(out, result)

    results = run_parallel(tasks, jobs, done)
    result["runs"] = rows
    i = 0
    for case in cases:
        for arm in arms:
            runs = results[i:i + trials]
            i += trials
            agg = aggregate(runs, case.get("roof_deg"))
            result["results"].append(dict({"case": case["name"], "arm": arm}, **agg))
    result["wall_s"] = round(time.perf_counter() - t0, 1)
    result["jobs"] = jobs
    result["complete"] = True
    if out:
        write_json_atomic(out, result)
    return result


def _sim_summary(cfg) -> Dict[str, Any]:
    """The simulator's fidelity parameters of a run (``cfg.sim``), JSON-ready."""
    import dataclasses
    out = {}
    for f in dataclasses.fields(cfg.sim):
        v = getattr(cfg.sim, f.name)
        out[f.name] = [float(x) for x in v] if hasattr(v, "__len__") else v
    return out


def _default_runner() -> Runner:
    from hexapod.tools.sim_runs import run_walk
    return run_walk


def slopes(cfg, trials: int = 5, pitches: Sequence[float] = (2, 4, 6), distance: float = 3.0,
           speed: float = 0.1, arms: Sequence[str] = DEFAULT_ARMS, seed: int = 0,
           time_factor: float = 1.5, runner: Optional[Runner] = None, progress: Progress = None,
           out: Optional[str] = None, jobs: int = 1, friction: Optional[float] = None,
           sim_overrides: Optional[Dict[str, Any]] = None,
           feet: str = "clean") -> Dict[str, Any]:
    """Paper Test 1: ascend each roof pitch N/12 at ``speed`` for ``distance`` (capped)."""
    from hexapod.sim_hal import make_terrain
    import dataclasses
    if not distance > 0 or not speed > 0:
        raise ValueError("distance and speed must be > 0 (got %g m, %g m/s)" % (distance, speed))
    cases = []
    notes = []
    for n in pitches:
        n = float(n)
        if not 0 < n < 24:
            raise ValueError("pitch %g/12 outside (0, 24)/12" % n)
        name = "pitch-%g/12" % n
        ter = make_terrain(name, **({} if friction is None else {"friction": friction}))
        ang = ter.segments[0].angle
        avail = (ter.goal_y - ter.start[1]) / math.cos(ang)      # along the slope
        walk = min(distance, avail)
        if walk < distance:
            notes.append("%s: %.2f m requested, the platform allows %.2f m between its start "
                         "and goal lines (%.2f m from the edges of the %.1f m roof); walked "
                         "%.2f m, stopping at the goal line"
                         % (name, distance, avail, ter.params["margin"], ter.params["length"],
                            walk))
        else:
            ter = dataclasses.replace(ter, goal_y=ter.start[1] + walk * math.cos(ang))
        cases.append({"name": name, "terrain": ter, "speed": speed,
                      "roof_deg": round(math.degrees(ang), 3), "distance_m": round(walk, 4),
                      "duration": round(time_factor * walk / speed + 5.0, 2)})
    meta = {"paper_test": "Test 1: diverse slopes (ascending)",
            "command": {"speed_mps": speed, "distance_requested_m": distance},
            "cases": [{k: c[k] for k in ("name", "roof_deg", "distance_m", "duration")}
                      for c in cases],
            "notes": notes}
    return _run_cases(cfg, "slopes", cases, arms, trials, seed, runner or _default_runner(),
                      progress, out, meta, jobs=jobs, sim_overrides=sim_overrides, feet=feet)


def foothold_choice(name: str) -> FootholdChoice:
    if name not in FOOTHOLD_SOURCES:
        raise ValueError("footholds: expected %s, got %r" % (" or ".join(FOOTHOLD_SOURCES),
                                                             name))
    return FOOTHOLD_SOURCES[name]


def with_footholds(cfg: Any, runner: Runner, name: str) -> Tuple[Any, Runner]:
    """The config and runner of foothold choice ``name`` (``FOOTHOLD_SOURCES``)."""
    choice = foothold_choice(name)
    if choice.configure is not None:
        cfg = choice.configure(cfg)
    if choice.source is None:
        return cfg, runner
    make = choice.source

    def run(run_cfg: Any, *a: Any, **k: Any) -> Dict[str, Any]:
        made: List[Any] = []

        def source(sim: Any) -> Any:
            made.append(make(sim, run_cfg))
            return made[-1]

        r = runner(run_cfg, *a, footholds=source, **k)
        if choice.report is not None:
            r.update(choice.report(made[-1] if made else None))
        return r
    return cfg, run


def with_feet(cfg: Any, feet: str) -> Tuple[Any, Optional[Dict[str, Any]]]:
    """The config and ``SimHal`` overrides of foot sensor model ``feet``: ``clean`` (what
    ``hexapod sim`` uses without --feet: the simulator's clean force-threshold contacts,
    ``SimFootContacts``) or ``fsr`` / ``switch`` (``sim_hal/foot_sensors.py``, with
    ``foot_sensors.kind`` set as ``hexapod sim --feet`` does)."""
    if feet not in FEET:
        raise ValueError("feet: expected %s, got %r" % (" or ".join(FEET), feet))
    if feet == "clean":
        return cfg, None
    return cfg.with_foot_sensors(kind=feet), {"feet": feet}


def transitions(cfg, trials: int = 10, terrains: Sequence[str] = TRANSITIONS,
                speed: float = 0.1, timeout: float = 25.0, arms: Sequence[str] = DEFAULT_ARMS,
                seed: int = 0, runner: Optional[Runner] = None, progress: Progress = None,
                out: Optional[str] = None, footholds: str = "plane", jobs: int = 1,
                friction: Optional[float] = None,
                sim_overrides: Optional[Dict[str, Any]] = None,
                feet: str = "clean") -> Dict[str, Any]:
    """Paper Test 2: cross each transition from its start line to its goal line.

    ``footholds``: ``plane`` (the controller as it is: every foot on the stance
    plane), ``contact`` (touch-down detection with the simulated foot contact
    sensors, ``firmware_py/touchdown.py``: the controller as it would run on a
    robot with foot switches), ``oracle`` (diagnostic: feet moved onto the true surface,
    ``tools/foothold_oracle.py`` -- a map of the ground, more than touch-down
    detection gives: swing feet also follow the true terrain with the true body pose;
    not available on the robot) or ``oracle-slope`` (diagnostic: the stance plane
    tilted to the best-fit plane of the true surface under the feet -- the most
    an estimate of the ground slope could give).
    """
    from hexapod.sim_hal import make_terrain
    if not speed > 0 or not timeout > 0:
        raise ValueError("speed and timeout must be > 0 (got %g m/s, %g s)" % (speed, timeout))
    cfg, run = with_footholds(cfg, runner or _default_runner(), footholds)
    cases = []
    for name in terrains:
        if name not in TRANSITIONS + EXTRA_TRANSITIONS:
            raise ValueError("unknown transition %r (known: %s)"
                             % (name, ", ".join(TRANSITIONS + EXTRA_TRANSITIONS)))
        ter = make_terrain(name, **({} if friction is None else {"friction": friction}))
        cases.append({"name": name, "terrain": ter, "speed": speed, "duration": timeout,
                      "start_to_goal_m": round(ter.goal_y - ter.start[1], 3)})
    meta = {"paper_test": "Test 2: surface transitions",
            "command": {"speed_mps": speed, "timeout_s": timeout}, "footholds": footholds,
            "cases": [{"name": c["name"], "start_to_goal_m": c["start_to_goal_m"],
                       "terrain": c["terrain"].describe()} for c in cases],
            "notes": ["success = reached the goal line with outcome ok; crossing time = start "
                      "of walking at the start line to the body crossing the goal line, mean "
                      "over successful trials; a run is stopped after %g s" % timeout]}
    note = FOOTHOLD_SOURCES[footholds].note
    if note:
        meta["notes"].append(note)
    return _run_cases(cfg, "transitions", cases, arms, trials, seed, run, progress, out, meta,
                      jobs=jobs, sim_overrides=sim_overrides, feet=feet)


# ------------------------------------------------------------------ formatting

def _fmt(v: Any, f: str = "%.0f") -> str:
    return "-" if v is None else f % v


def _rng(d: Optional[Dict[str, float]], f: str = "%.1f") -> str:
    return "-" if not d else ("%s..%s" % (f % d["min"], f % d["max"]))


def format_table(result: Dict[str, Any]) -> str:
    """The human-readable table of an experiment result."""
    lines = []
    exp = result["experiment"]
    lines.append("%s (%s), %d trial(s) per case and arm, seeds %s" % (
        exp, result.get("paper_test", ""), result["trials"],
        ",".join(str(s) for s in result["seeds"])))
    lines.append("arms: " + "; ".join("%s = %s posture + %s swing" % (a, v["controller"], v["swing"])
                                      for a, v in result["arms"].items()))
    if exp == "slopes":
        hdr = ("%-11s %-8s %6s %5s %6s %6s %6s %-13s %-13s %-13s %-12s %-11s %s" % (
            "case", "arm", "succ", "fell", "stuck", "SMmean", "SMmin", "roll deg",
            "pitch deg", "pitch-roof", "vz acc m/s2", "height mm", "dist m"))
        lines.append(hdr)
        lines.append("-" * len(hdr))
        for r in result["results"]:
            lines.append("%-11s %-8s %5.0f%% %5d %6d %6s %6s %-13s %-13s %-13s %-12s %-11s %s" % (
                r["case"], r["arm"], 100 * (r["success_rate"] or 0), r["outcomes"]["fell"],
                r["outcomes"]["stuck"], _fmt(r["margin_mean_mm"]), _fmt(r["margin_min_mm"]),
                _rng(r["roll_deg"]), _rng(r["pitch_deg"]), _rng(r.get("pitch_rel_roof_deg")),
                _rng(r["vertical_accel_mps2"], "%.2f"), _rng(r["body_height_mm"], "%.0f"),
                _fmt((r["distance_made_good_m"] or {}).get("mean"), "%.2f")))
        lines.append("SMmean / SMmin: mean over trials of each trial's mean / minimum true "
                     "stability margin (mm); ranges are extremes over all trials")
    else:
        hdr = "%-10s %-8s %6s %5s %5s %6s %6s %-18s %s" % (
            "case", "arm", "succ", "fell", "stuck", "fault", "short", "crossing s mean",
            "SMmean / SMmin mm")
        lines.append(hdr)
        lines.append("-" * len(hdr))
        for r in result["results"]:
            ct = r["crossing_time_s"]
            lines.append("%-10s %-8s %5.0f%% %5d %5d %6d %6d %-18s %s / %s" % (
                r["case"], r["arm"], 100 * (r["success_rate"] or 0), r["outcomes"]["fell"],
                r["outcomes"]["stuck"], r["outcomes"]["faulted"],
                r["short"],
                "-" if not ct else "%.1f (%.1f..%.1f)" % (ct["mean"], ct["min"], ct["max"]),
                _fmt(r["margin_mean_mm"]), _fmt(r["margin_min_mm"])))
        lines.append("short: walked but did not reach the goal line within the timeout; "
                     "crossing time over successful trials")
    for n in result.get("notes", []):
        lines.append("note: " + n)
    lines.append("wall time %.1f s on %s cores" % (result.get("wall_s", 0.0),
                                                   result["machine"].get("cpus")))
    return "\n".join(lines)


def print_progress(line: str) -> None:
    print(line, file=sys.stderr, flush=True)
