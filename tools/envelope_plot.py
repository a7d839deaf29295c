"""Tables and the heat-map picture of an envelope result (``tools/envelope.py``).

``format_table(result)`` gives markdown tables (one block per gait and arm: success,
worst-foot slip, downhill creep, supervisor-action downhill motion, minimum margin,
each over direction x pitch); ``plot(result, path)`` a PNG with one row of heat maps
per gait and arm: success rate, worst-foot stance slip and downhill body creep over
pitch x direction, each cell annotated with its value (and the failure cause).

Slip cells: walks show mm per metre made good (mean over the trials of each trial's
worst foot); ``turn`` and ``stand`` rows show the worst foot's total slip in mm for the
whole turn / stand (no distance to divide by), marked "mm".
"""
from typing import Any, Dict, List, Optional, Tuple

ABBREV = {"tilt": "tilt", "tilt_high": "tilt_high", "stand_up": "no stand"}
GAIT_ORDER = ("tripod", "ripple", "wave")


def _cells(result: Dict[str, Any]) -> Dict[Tuple[str, str], Dict[Tuple[str, float], Any]]:
    """(gait, arm) -> (direction, pitch) -> the cell's aggregate."""
    out: Dict[Tuple[str, str], Dict[Tuple[str, float], Any]] = {}
    for r in result["results"]:
        out.setdefault((r["gait"], r["arm"]), {})[(r["direction"], float(r["pitch"]))] = r
    return out


def _group_key(item: Any) -> Tuple[int, str]:
    (gait, arm), _ = item
    return (GAIT_ORDER.index(gait) if gait in GAIT_ORDER else 99, arm)


def cause(cell: Dict[str, Any]) -> str:
    """Short reason of the failures of a cell: falls, else refusals to stand up (a fault
    when calibration ended: the roof's tilt above ``tilt_crouch_deg``), else the most
    frequent fault, else 'slid' (more than envelope.SLIDE_LIMIT down the roof), else
    'short' (did not make the distance in time)."""
    if cell["successes"] == cell["trials"]:
        return ""
    if cell["falls"]:
        return "fell %d" % cell["falls"]
    if cell["faults"].get("stand_up"):
        return "no stand %d" % cell["faults"]["stand_up"]
    if cell["faults"]:
        name = max(sorted(cell["faults"]), key=lambda f: cell["faults"][f])
        return ABBREV.get(name, name)
    if cell.get("outcomes", {}).get("slid"):
        return "slid %d" % cell["outcomes"]["slid"]
    return "short"


def slip_value(cell: Dict[str, Any]) -> Tuple[Optional[float], str]:
    """(value, unit) of the slip cell (module doc)."""
    if cell["direction"] in ("turn", "stand"):
        return cell.get("slip_max_mm_mean"), "mm"
    return cell.get("slip_max_per_m_mean"), "mm/m"


def creep_value(cell: Dict[str, Any]) -> Optional[float]:
    """Worst downhill body creep of a cell: walks across / diagonally off their path;
    turn and stand from 5 s after ready (``creep_downhill_settled_mm``); None for up /
    down walks (0 by definition)."""
    if cell["direction"] in ("up", "down"):
        return None
    if cell["direction"] in ("turn", "stand"):
        return cell.get("creep_downhill_settled_max_mm")
    return cell.get("creep_downhill_max_mm")


def _fmt(v: Optional[float], f: str = "%.1f") -> str:
    if v is None:
        return "-"
    s = f % v
    return s[1:] if s.startswith("-") and not s.strip("-0.") else s      # no "-0"


def _table(cells: Dict[Tuple[str, float], Any], dirs: List[str], pitches: List[float],
           title: str, value) -> List[str]:
    lines = ["", title, "", "| direction | " + " | ".join("%g/12" % p for p in pitches) + " |",
             "|---|" + "---|" * len(pitches)]
    for d in dirs:
        row = [value(cells[(d, p)]) if (d, p) in cells else "" for p in pitches]
        lines.append("| %s | %s |" % (d, " | ".join(row)))
    return lines


def format_table(result: Dict[str, Any]) -> str:
    """Markdown tables of the result (module doc)."""
    pitches = [float(p) for p in result["pitches_n12"]]
    dirs = list(result["directions"])
    lines = ["envelope: %d trial(s) per cell, seeds %s, walk=%s, distance %.2f m at %.2f m/s, "
             "turn %.0f deg/s, stand %.0f s, mu %.2f" % (
                 result["trials"], ",".join(str(s) for s in result["seeds"]), result["walk"],
                 result["params"]["distance"], result["params"]["speed"],
                 result["params"]["yaw_rate_dps"], result["params"]["stand_time"],
                 result["params"]["friction"])]
    for (gait, arm), cells in sorted(_cells(result).items(), key=_group_key):
        head = "gait %s, arm %s: " % (gait, arm)
        lines += _table(cells, dirs, pitches, head + "success (successes/trials, cause)",
                        lambda c: "%d/%d%s" % (c["successes"], c["trials"],
                                               (" " + cause(c)) if cause(c) else ""))
        lines += _table(cells, dirs, pitches, head + "worst-foot stance slip, mm per m "
                        "(turn, stand: mm in total), mean over trials",
                        lambda c: _fmt(slip_value(c)[0]))
        lines += _table(cells, dirs, pitches, head + "body creep downhill off the path (turn, "
                        "stand: from 5 s after ready), mm (worst trial)", lambda c: _fmt(creep_value(c)))
        if ("stand", pitches[0]) in cells:
            lines += _table(cells, ["stand"], pitches, head + "stand: mean downhill motion "
                            "of the feet, mm (worst trial)",
                            lambda c: _fmt(c.get("feet_downhill_max_mm")))
        lines += _table(cells, dirs, pitches, head + "downhill motion while a supervisor "
                        "action was active, mm (worst trial)",
                        lambda c: _fmt(c.get("ridge_increase_max_mm")))
        lines += _table(cells, dirs, pitches, head + "minimum true stability margin, mm "
                        "(worst trial)", lambda c: _fmt(c.get("margin_worst_mm"), "%.0f"))
    lines.append("")
    lines.append("wall time %.0f s, %s jobs" % (result.get("wall_s", 0.0), result.get("jobs")))
    return "\n".join(lines)


def _grid(cells: Dict[Tuple[str, float], Any], dirs: List[str], pitches: List[float],
          value) -> Any:
    import numpy as np
    a = np.full((len(dirs), len(pitches)), np.nan)
    for i, d in enumerate(dirs):
        for j, p in enumerate(pitches):
            c = cells.get((d, p))
            v = None if c is None else value(c)
            if v is not None:
                a[i, j] = v
    return a


def _panel(ax: Any, a: Any, dirs: List[str], pitches: List[float], title: str, cmap: str,
           vmin: float, vmax: float, text, fig: Any, label: str) -> None:
    import numpy as np
    im = ax.imshow(np.clip(a, vmin, vmax), cmap=cmap, vmin=vmin, vmax=vmax, aspect="auto")
    ax.set_xticks(range(len(pitches)))
    ax.set_xticklabels(["%g/12" % p for p in pitches], fontsize=8)
    ax.set_yticks(range(len(dirs)))
    ax.set_yticklabels(dirs, fontsize=8)
    ax.set_xlabel("roof pitch", fontsize=8)
    ax.set_title(title, fontsize=9)
    colours = im.cmap(im.norm(np.clip(a, vmin, vmax)))
    for i in range(len(dirs)):
        for j in range(len(pitches)):
            s = text(i, j)
            if s:
                r, g, b = colours[i, j, :3]
                dark = np.isfinite(a[i, j]) and 0.3 * r + 0.59 * g + 0.11 * b < 0.5
                ax.text(j, i, s, ha="center", va="center", fontsize=6.5,
                        color="white" if dark else "black")
    cb = fig.colorbar(im, ax=ax, fraction=0.046, pad=0.03)
    cb.set_label(label, fontsize=8)
    cb.ax.tick_params(labelsize=7)


def _row(fig: Any, ax: Any, tag: str, cells: Dict[Tuple[str, float], Any], dirs: List[str],
         pitches: List[float]) -> None:
    """One gait and arm: success, slip and creep panels."""
    import numpy as np

    def cell(i: int, j: int) -> Optional[Dict[str, Any]]:
        return cells.get((dirs[i], pitches[j]))

    def succ_text(i: int, j: int) -> str:
        c = cell(i, j)
        return "" if c is None else "%d/%d%s" % (c["successes"], c["trials"],
                                                 ("\n" + cause(c)) if cause(c) else "")

    def slip_text(i: int, j: int) -> str:
        c = cell(i, j)
        v, unit = (None, "") if c is None else slip_value(c)
        return "" if v is None else ("%.0f" % v if v >= 10 else "%.1f" % v) + (
            "\nmm" if unit == "mm" else "")

    def creep_text(i: int, j: int) -> str:
        c = cell(i, j)
        v = creep_value(c) if c is not None else None
        return "" if v is None else _fmt(v, "%.0f")

    _panel(ax[0], _grid(cells, dirs, pitches, lambda c: c["success_rate"]), dirs, pitches,
           "%s: success (runs, cause of failures)" % tag, "RdYlGn", 0.0, 1.0, succ_text,
           fig, "success rate")
    slip = _grid(cells, dirs, pitches, lambda c: slip_value(c)[0])
    _panel(ax[1], np.log10(np.maximum(slip, 0.1)), dirs, pitches,
           "%s: worst-foot stance slip, mm/m (turn, stand: mm)" % tag, "magma_r",
           -1.0, 3.0, slip_text, fig, "log10 slip (5 mm/m target = 0.7)")
    creep = _grid(cells, dirs, pitches, creep_value)
    _panel(ax[2], np.log10(np.maximum(creep, 1.0)), dirs, pitches, "%s: body creep downhill, mm (off the path; turn, stand: "
           "after 5 s)" % tag,
           "Reds", 0.0, 3.0, creep_text, fig, "log10 mm, worst trial (5 mm = 0.7)")


def plot(result: Dict[str, Any], path: str) -> str:
    """The PNG (module doc); returns ``path``."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    pitches = [float(p) for p in result["pitches_n12"]]
    dirs = list(result["directions"])
    groups = sorted(_cells(result).items(), key=_group_key)
    fig, axes = plt.subplots(len(groups), 3, figsize=(17, 0.55 * len(dirs) * len(groups) + 1.6),
                             squeeze=False)
    for row, ((gait, arm), cells) in enumerate(groups):
        _row(fig, axes[row], "%s gait (%s)" % (gait, arm), cells, dirs, pitches)
    p = result["params"]
    fig.suptitle("Envelope (issue 11): %d seeds per cell, %.1f m at %.2f m/s (walk=%s), "
                 "turn 360 deg at %.0f deg/s, stand %.0f s, mu %.1f" % (
                     result["trials"], p["distance"], p["speed"], result["walk"],
                     p["yaw_rate_dps"], p["stand_time"], p["friction"]), fontsize=10)
    fig.tight_layout(rect=(0, 0, 1, 0.97))
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
