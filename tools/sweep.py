"""``hexapod experiment sweep``: the generality sweep of issue 10 (workstation side).

Every member of the transition family (``sim_hal.terrain.family_scene``) -- ridges
(change of direction, deg), valleys (dihedral, deg), steps up and down (mm) -- on a
level roof and on a 4/12 pitch, crossed square-on (``straight``) and at 45 deg
(``oblique``), for each arm (``tools/experiments.ARMS``), with one foothold source
(``--footholds``, ``experiment_choices.FOOTHOLD_SOURCES``) and one foot sensor model
(``--feet``), ``trials`` paired seeds each (trial k of every case and arm: seed
``seed + k``). Every run is ``tools.sim_runs.run_walk`` from the start line to the goal
line (0.8 m further on in y), stopped ``timeout`` s after walking starts.

Choices (the issue leaves them open; all are parameters):

* Oblique cases turn the robot, not the roof: it starts yawed 45 deg in the approach
  face and walks diagonally (``family_scene(yaw=45)``; the start and goal lines stay
  the same, the walk between them is ~1.13 m). On a 4/12 approach the diagonal walk
  drifts across the slope (about 1.1 m sideways by the end of a run, measured), so the
  oblique cases use a ``OBLIQUE_WIDTH`` = 3.0 m wide platform (straight: the 2.0 m
  one of the named scenes) to keep the robot on the roof.
* The flat reference: per arm and seed, the same controller walks ``flat`` ground
  from rest to a goal line ``REFERENCE_DISTANCES`` (0.8 and 1.2 m) ahead; the line
  through the two mean times, ``t(d) = t0 + d / v``, gives the reference time of a
  case at its path length ``d`` from the start to the goal point along the surface
  (straight-line walk over the approach and exit faces, in the walking direction).
  ``crossing_ratio`` = crossing time / reference time (issue target: <= 1.15).
* Classes of a run, from the simulator's ground truth (``run_walk(feet_truth=True)``):

  - ``success``       reached the goal line, outcome ok;
  - ``fell``          tipped, body on the roof, or off the platform;
  - ``foot_off_roof`` a foot beyond the platform's edge (at the end, or while walking);
  - ``clean_stop``    a latched supervisor stop with all six feet on the roof surface
                      (within ``sim_runs.FOOT_ON_SURFACE`` = 10 mm) at the end;
  - ``stop_foot_up``  a latched stop with a foot not on the surface (held in the air);
  - ``stuck``         stepping in place (outcome stuck) or still walking at the timeout
                      short of the goal line.

  A success during which a foot was beyond the platform's edge is counted in
  ``edge_runs`` (it would be a foot off the roof on a roof of this width).
* Per (case, arm): ``experiments.aggregate`` plus the classes, the fault names (how
  many runs raised each), the mean crossing ratio over successes and the worst true
  stability margin. Per arm (``summary``): the same over the whole sweep.
* One representative run per arm (``representative`` case, trial 0) also records its
  time series (margin, pitch, roll, height) for the plot.
"""
import math
import sys
import time
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

from hexapod.tools import experiments as ex
from hexapod.tools.experiment_choices import (CROSSINGS, DEFAULT_REPRESENTATIVE,  # noqa: F401
                                               DEFAULT_RIDGES, DEFAULT_STEPS, DEFAULT_VALLEYS,
                                               ROOFS)

OBLIQUE_WIDTH = 3.0
REFERENCE_DISTANCES = (0.8, 1.2)
CLASSES = ("success", "clean_stop", "stop_foot_up", "stuck", "foot_off_roof", "fell")
FAILURE_CLASSES = CLASSES[1:]
SERIES_DT = 0.05

Progress = Optional[Callable[[int, int, Dict[str, Any]], None]]


# ---------------------------------------------------------------------- the grid

def case_name(kind: str, value: float, roof: str, crossing: str) -> str:
    v = ("%+g" % value) if kind == "step" else "%g" % value
    return "%s%s-%s-%s" % (kind, v, roof, crossing)


def path_length(terrain: Any) -> float:
    """Start point to goal line along the surface, walking straight in the start heading
    (plan direction from the start rotation), m; steps' risers not counted."""
    rot = terrain.start_rotation()
    fwd = rot[:, 1]
    plan = math.atan2(-fwd[0], fwd[1])
    y0, y1 = terrain.start[1], terrain.goal_y
    total = 0.0
    for s in terrain.segments:
        a, b = max(s.y0, y0), min(s.y1, y1)
        if b > a:
            dz = math.tan(s.angle) * (b - a)
            total += math.sqrt(((b - a) / math.cos(plan)) ** 2 + dz ** 2)
    return total


def make_cases(ridges: Sequence[float] = DEFAULT_RIDGES,
               valleys: Sequence[float] = DEFAULT_VALLEYS,
               steps: Sequence[float] = DEFAULT_STEPS, roofs: Sequence[str] = ROOFS,
               crossings: Sequence[str] = tuple(CROSSINGS),
               friction: Optional[float] = None) -> List[Dict[str, Any]]:
    """The sweep's cases (terrain built), in grid order: kind, value, roof, crossing."""
    from hexapod.sim_hal import family_scene
    for c in crossings:
        if c not in CROSSINGS:
            raise ValueError("crossing: expected %s, got %r" % (" or ".join(CROSSINGS), c))
    extra = {} if friction is None else {"friction": friction}
    cases = []
    for kind, values in (("ridge", ridges), ("valley", valleys), ("step", steps)):
        for v in values:
            for roof in roofs:
                for c in crossings:
                    yaw = CROSSINGS[c]
                    kw = dict(extra, width=OBLIQUE_WIDTH) if yaw else dict(extra)
                    ter = family_scene(kind, v, roof, yaw=yaw, **kw)
                    cases.append({"name": case_name(kind, v, roof, c), "kind": kind,
                                  "value": float(v), "roof": roof, "crossing": c,
                                  "terrain": ter, "path_m": round(path_length(ter), 4),
                                  "crease_y_m": round(ter.params["margin"]
                                                      + ter.params["approach"], 4),
                                  "goal_y_m": round(ter.goal_y, 4)})
    if not cases:
        raise ValueError("the sweep has no cases (every list empty)")
    names = [c["name"] for c in cases]
    if len(set(names)) != len(names):
        raise ValueError("the sweep lists a case twice")
    return cases


# ---------------------------------------------------------------------- one run

def classify(run: Dict[str, Any]) -> str:
    """The run's class (module docstring), from its ground truth."""
    if ex.success(run):
        return "success"
    if run.get("outcome") == "fell":
        return "fell"
    feet = run.get("feet_end") or {}
    if int(feet.get("over_roof", 6)) < 6 or int(run.get("foot_off_roof_ticks") or 0) > 0:
        return "foot_off_roof"
    if run.get("outcome") == "faulted":
        return "clean_stop" if int(feet.get("on_roof", 0)) == 6 else "stop_foot_up"
    return "stuck"


ROW_KEYS = ("outcome", "reached_goal", "crossing_time_s", "distance_made_good_m",
            "lateral_drift_m", "walk_time_s", "margin_mm", "margin_contact_mm",
            "no_support_ticks", "margin_ticks", "pitch_deg", "roll_deg", "body_height_mm",
            "faults", "final_state", "feet_end", "foot_off_roof_ticks", "wall_s",
            "oracle_max_dz_mm", "series")


def _row(key: Tuple[str, str, int, int], r: Dict[str, Any]) -> Dict[str, Any]:
    case, arm, k, seed = key
    row = {"case": case, "arm": arm, "trial": k, "seed": seed}
    row.update({x: r[x] for x in ROW_KEYS if x in r})
    row["class"] = classify(r)
    return row


# ---------------------------------------------------------------------- aggregates

def _count(items: Sequence[str]) -> Dict[str, int]:
    out: Dict[str, int] = {}
    for x in items:
        out[x] = out.get(x, 0) + 1
    return dict(sorted(out.items()))


def reference(rows: List[Dict[str, Any]], arms: Sequence[str]) -> Dict[str, Any]:
    """Per arm: the flat reference times and the line ``t0 + d / v`` through them."""
    out: Dict[str, Any] = {}
    for arm in arms:
        pts = []
        times: Dict[str, List[Optional[float]]] = {}
        for d in REFERENCE_DISTANCES:
            ts = [r.get("crossing_time_s") for r in rows
                  if r["arm"] == arm and r["case"] == _ref_name(d)]
            times["%g" % d] = ts
            ok = [float(t) for t in ts if t is not None]
            if ok and len(ok) == len(ts):
                pts.append((d, sum(ok) / len(ok)))
        fit = None
        if len(pts) == 2 and pts[1][1] > pts[0][1]:
            (d0, t_a), (d1, t_b) = pts
            v = (d1 - d0) / (t_b - t_a)
            fit = {"t0_s": round(t_a - d0 / v, 3), "speed_mps": round(v, 4)}
        out[arm] = {"times_s": times, "fit": fit}
    return out


def _ref_name(d: float) -> str:
    return "flat-%gm" % d


def ref_time(ref: Dict[str, Any], arm: str, path_m: float) -> Optional[float]:
    fit = (ref.get(arm) or {}).get("fit")
    return None if not fit else fit["t0_s"] + path_m / fit["speed_mps"]


def aggregate_case(runs: List[Dict[str, Any]], ref_s: Optional[float]) -> Dict[str, Any]:
    agg = ex.aggregate(runs)
    classes = [r["class"] for r in runs]
    agg["classes"] = {c: classes.count(c) for c in CLASSES}
    agg["fault_names"] = _count([f for r in runs for f in set(r.get("faults") or [])])
    agg["edge_runs"] = sum(1 for r in runs if int(r.get("foot_off_roof_ticks") or 0) > 0)
    ct = agg.get("crossing_time_s")
    agg["reference_time_s"] = None if ref_s is None else round(ref_s, 3)
    agg["crossing_ratio"] = (round(ct["mean"] / ref_s, 3) if ct and ref_s else None)
    ratios = [float(r["crossing_time_s"]) / ref_s for r in runs
              if ref_s and r["class"] == "success" and r.get("crossing_time_s") is not None]
    agg["crossing_ratio_max"] = round(max(ratios), 3) if ratios else None
    return agg


def summarize(results: List[Dict[str, Any]], rows: List[Dict[str, Any]],
              arms: Sequence[str]) -> Dict[str, Any]:
    """Per arm over the whole sweep: successes, classes, faults, margins, ratios."""
    out: Dict[str, Any] = {}
    for arm in arms:
        res = [r for r in results if r["arm"] == arm]
        runs = [r for r in rows if r["arm"] == arm and not r["case"].startswith("flat-")]
        n = len(runs)
        ok = sum(1 for r in runs if r["class"] == "success")
        ratios = [r["crossing_ratio"] for r in res if r.get("crossing_ratio") is not None]
        worst = [r["margin_worst_mm"] for r in res if r.get("margin_worst_mm") is not None]
        out[arm] = {
            "runs": n, "successes": ok, "success_rate": round(ok / n, 4) if n else None,
            "cases_all_success": sum(1 for r in res if r["successes"] == r["trials"]),
            "cases": len(res),
            "classes": {c: sum(1 for r in runs if r["class"] == c) for c in CLASSES},
            "falls": sum(1 for r in runs if r["class"] == "fell"),
            "fault_names": _count([f for r in runs for f in set(r.get("faults") or [])]),
            "edge_runs": sum(1 for r in runs if int(r.get("foot_off_roof_ticks") or 0) > 0),
            "crossing_ratio_mean": round(sum(ratios) / len(ratios), 3) if ratios else None,
            "crossing_ratio_max": max(ratios) if ratios else None,
            "cases_ratio_le_1_15": sum(1 for x in ratios if x <= 1.15),
            "margin_worst_mm": min(worst) if worst else None,
        }
    return out


# ---------------------------------------------------------------------- the engine

def sweep(cfg, cases: List[Dict[str, Any]], trials: int = 3,
          arms: Sequence[str] = ex.DEFAULT_ARMS, footholds: str = "plane",
          feet: str = "clean", speed: float = 0.1, timeout: float = 25.0, seed: int = 0,
          jobs: int = 1, out: Optional[str] = None, progress: Progress = None,
          representative: Optional[str] = DEFAULT_REPRESENTATIVE,
          runner: Optional[ex.Runner] = None) -> Dict[str, Any]:
    """Run the sweep (module docstring); return its JSON-ready result."""
    from hexapod.sim_hal import make_terrain
    if trials < 1 or jobs < 1:
        raise ValueError("trials and jobs must be >= 1 (got %d, %d)" % (trials, jobs))
    if not speed > 0 or not timeout > 0:
        raise ValueError("speed and timeout must be > 0 (got %g m/s, %g s)" % (speed, timeout))
    arms = ex.check_arms(arms)
    cfg, run = ex.with_footholds(cfg, runner or ex._default_runner(), footholds)
    cfg, sim_overrides = ex.with_feet(cfg, feet)
    names = [c["name"] for c in cases]
    rep = representative if representative in names else names[0]
    refs = [{"name": _ref_name(d), "terrain": make_terrain("flat", goal=d), "path_m": d}
            for d in REFERENCE_DISTANCES]
    keys: List[Tuple[str, str, int, int]] = []
    tasks = []
    for case in refs + cases:
        for arm in arms:
            for k in range(trials):
                keys.append((case["name"], arm, k, seed + k))
                tasks.append((run, (cfg, case["terrain"]), dict(
                    duration=timeout, vx=0.0, vy=speed, yaw_rate=0.0,
                    controller=ex.ARMS[arm]["controller"], swing=ex.ARMS[arm]["swing"],
                    seed=seed + k, realism=True, stop_at_goal=True, feet_truth=True,
                    series_dt=SERIES_DT if case["name"] == rep and k == 0 else None,
                    **({"sim_overrides": sim_overrides} if sim_overrides else {}))))
    result: Dict[str, Any] = {
        "experiment": "sweep", "paper_test": "issue 10: generality sweep of the transitions",
        "arms": {a: ex.ARMS[a] for a in arms}, "trials": trials,
        "seeds": [seed + k for k in range(trials)], "footholds": footholds, "feet": feet,
        "command": {"speed_mps": speed, "timeout_s": timeout},
        "representative": rep, "reference_distances_m": list(REFERENCE_DISTANCES),
        "oblique_width_m": OBLIQUE_WIDTH, "classes": list(CLASSES),
        "cases": [{k: c[k] for k in ("name", "kind", "value", "roof", "crossing", "path_m",
                                     "crease_y_m", "goal_y_m")} for c in cases],
        "terrains": {c["name"]: c["terrain"].describe() for c in cases},
        "machine": ex.machine(), "config": cfg.source, "complete": False,
        "runs": [], "results": []}
    note = ex.FOOTHOLD_SOURCES[footholds].note
    result["notes"] = [note] if note else []
    rows: List[Optional[Dict[str, Any]]] = [None] * len(tasks)
    t0 = time.perf_counter()

    def done(i: int, r: Dict[str, Any]) -> None:
        rows[i] = _row(keys[i], r)
        if progress is not None:
            progress(sum(1 for x in rows if x is not None), len(tasks), rows[i])
        if out:
            result["runs"] = [x for x in rows if x is not None]
            result["wall_s"] = round(time.perf_counter() - t0, 1)
            ex.write_json_atomic(out, result)

    ex.run_parallel(tasks, jobs, done)
    final = [x for x in rows if x is not None]
    result["runs"] = final
    ref = reference(final, arms)
    result["reference"] = ref
    for case in cases:
        for arm in arms:
            runs = [x for x in final if x["case"] == case["name"] and x["arm"] == arm]
            agg = aggregate_case(runs, ref_time(ref, arm, case["path_m"]))
            result["results"].append(dict({"case": case["name"], "arm": arm}, **agg))
    result["summary"] = summarize(result["results"], final, arms)
    result["wall_s"] = round(time.perf_counter() - t0, 1)
    result["jobs"] = jobs
    result["complete"] = True
    if out:
        ex.write_json_atomic(out, result)
    return result


# ---------------------------------------------------------------------- progress

class ProgressBar:
    """A one-line progress bar on stderr (a line per 5 % when stderr is not a terminal)."""

    def __init__(self, stream: Any = None, width: int = 30):
        self.stream = stream or sys.stderr
        self.width = width
        self.t0 = time.perf_counter()
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.ok = 0
        self.last = -1

    def __call__(self, n: int, total: int, row: Dict[str, Any]) -> None:
        self.ok += row.get("class") == "success"
        el = time.perf_counter() - self.t0
        eta = el / n * (total - n) if n else 0.0
        fill = int(self.width * n / total)
        line = "[%s%s] %d/%d runs, %d ok, %s %s: %s, %.0f s, eta %.0f s" % (
            "#" * fill, "." * (self.width - fill), n, total, self.ok, row["case"], row["arm"],
            row.get("class"), el, eta)
        if self.tty:
            self.stream.write("\r" + line[:160].ljust(160) + ("\n" if n == total else ""))
        elif n == total or 20 * n // total != self.last:
            self.last = 20 * n // total
            self.stream.write(line + "\n")
        self.stream.flush()


# ---------------------------------------------------------------------- formatting

def format_table(result: Dict[str, Any]) -> str:
    lines = ["sweep: %d case(s) x %d arm(s) x %d trial(s), footholds %s, feet %s" % (
        len(result["cases"]), len(result["arms"]), result["trials"], result["footholds"],
        result["feet"])]
    for arm, ref in result.get("reference", {}).items():
        fit = ref.get("fit")
        lines.append("flat reference %s: %s" % (
            arm, "t(d) = %.2f s + d / %.3f m/s" % (fit["t0_s"], fit["speed_mps"])
            if fit else "not measured (a flat run failed)"))
    hdr = "%-28s %-8s %5s %-20s %8s %6s %7s %s" % (
        "case", "arm", "succ", "classes (non-success)", "cross s", "ratio", "SMworst",
        "faults")
    lines += [hdr, "-" * len(hdr)]
    for r in result["results"]:
        cls = ",".join("%s %d" % (c, n) for c, n in r["classes"].items()
                       if n and c != "success") or "-"
        ct = r.get("crossing_time_s")
        lines.append("%-28s %-8s %2d/%-2d %-20s %8s %6s %7s %s" % (
            r["case"], r["arm"], r["successes"], r["trials"], cls,
            "-" if not ct else "%.1f" % ct["mean"],
            "-" if r.get("crossing_ratio") is None else "%.2f" % r["crossing_ratio"],
            "-" if r.get("margin_worst_mm") is None else "%.0f" % r["margin_worst_mm"],
            ",".join("%s %d" % kv for kv in r["fault_names"].items()) or "-"))
    for arm, s in result.get("summary", {}).items():
        lines.append("%s: %d/%d runs crossed (%.0f %%), %d/%d cases all trials; falls %d; "
                     "classes %s; ratio mean %s max %s; worst margin %s mm" % (
                         arm, s["successes"], s["runs"], 100 * (s["success_rate"] or 0),
                         s["cases_all_success"], s["cases"], s["falls"],
                         ", ".join("%s %d" % kv for kv in s["classes"].items() if kv[1]),
                         s["crossing_ratio_mean"], s["crossing_ratio_max"],
                         s["margin_worst_mm"]))
    for n in result.get("notes", []):
        lines.append("note: " + n)
    lines.append("wall time %.1f s, %s job(s)" % (result.get("wall_s", 0.0), result.get("jobs")))
    return "\n".join(lines)
