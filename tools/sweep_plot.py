"""PNG plots of a sweep result (``tools/sweep.py``; matplotlib, headless).

* ``sweep_success.png``  -- success per case and arm: one heat map per arm, a row per
  transition (ridge / valley / step value), a column per roof x crossing; each cell
  says n/N and the failure classes' initials (S clean stop, U stop with a foot up,
  K stuck, E foot off the roof, F fell).
* ``sweep_crossing.png`` -- crossing time over the flat reference (the same layout;
  green <= 1.15, the issue's target), the reference line per arm in the title.
* ``sweep_run.png``      -- the representative case, trial 0, each arm: true
  stability margin, pitch and roll against time, the crease / step crossing marked.
"""
import os
from typing import Any, Dict, List, Tuple

CLASS_MARK = {"clean_stop": "S", "stop_foot_up": "U", "stuck": "K", "foot_off_roof": "E",
              "fell": "F"}


def _layout(result: Dict[str, Any]) -> Tuple[List[str], List[str]]:
    rows: List[str] = []
    cols: List[str] = []
    for c in result["cases"]:
        r = "%s %s" % (c["kind"], ("%+g mm" % c["value"]) if c["kind"] == "step"
                       else "%g deg" % c["value"])
        col = "%s\n%s" % (c["roof"], c["crossing"])
        if r not in rows:
            rows.append(r)
        if col not in cols:
            cols.append(col)
    return rows, cols


def _cell(result: Dict[str, Any], case: Dict[str, Any]) -> Tuple[str, str]:
    r = "%s %s" % (case["kind"], ("%+g mm" % case["value"]) if case["kind"] == "step"
                   else "%g deg" % case["value"])
    return r, "%s\n%s" % (case["roof"], case["crossing"])


def _grid(result: Dict[str, Any], arm: str, value) -> Tuple[Any, List[List[str]]]:
    import numpy as np
    rows, cols = _layout(result)
    z = np.full((len(rows), len(cols)), np.nan)
    text = [["" for _ in cols] for _ in rows]
    by = {(r["case"], r["arm"]): r for r in result["results"]}
    for case in result["cases"]:
        res = by.get((case["name"], arm))
        if res is None:
            continue
        r, c = _cell(result, case)
        i, j = rows.index(r), cols.index(c)
        z[i, j], text[i][j] = value(res)
    return z, text


def _success(res: Dict[str, Any]) -> Tuple[float, str]:
    marks = "".join("%s%s" % (CLASS_MARK[c], n if n > 1 else "")
                    for c, n in res["classes"].items() if n and c in CLASS_MARK)
    return res["success_rate"], "%d/%d%s" % (res["successes"], res["trials"],
                                             ("\n" + marks) if marks else "")


def _ratio(res: Dict[str, Any]) -> Tuple[float, str]:
    x = res.get("crossing_ratio")
    ct = res.get("crossing_time_s")
    if x is None:
        return float("nan"), "-"
    return x, "%.2f\n%.1f s" % (x, ct["mean"])


def _heat(result: Dict[str, Any], path: str, value, title: str, cmap: str, vmin: float,
          vmax: float, label: str, subtitle=None) -> str:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    arms = list(result["arms"])
    rows, cols = _layout(result)
    height = 0.42 * len(rows) + 2.2
    fig, axes = plt.subplots(1, len(arms), figsize=(1.3 * len(cols) * len(arms) + 2.5, height),
                             squeeze=False)
    im = None
    for ax, arm in zip(axes[0], arms):
        z, text = _grid(result, arm, value)
        im = ax.imshow(z, cmap=cmap, vmin=vmin, vmax=vmax, aspect="auto")
        for i in range(len(rows)):
            for j in range(len(cols)):
                ax.text(j, i, text[i][j] or "n/a", ha="center", va="center", fontsize=7)
        ax.set_xticks(range(len(cols)))
        ax.set_xticklabels(cols, fontsize=8)
        ax.set_yticks(range(len(rows)))
        ax.set_yticklabels(rows if ax is axes[0][0] else [], fontsize=8)
        summ = result.get("summary", {}).get(arm)
        head = arm if not summ else "%s: %d/%d runs crossed, %d fell" % (
            arm, summ["successes"], summ["runs"], summ["falls"])
        ax.set_title(head + ("" if subtitle is None else "\n" + subtitle(arm)), fontsize=9)
    fig.subplots_adjust(top=1.0 - 1.3 / height, bottom=0.9 / height)
    fig.suptitle(title, fontsize=10, y=1.0 - 0.15 / height, va="top")
    if im is not None:
        fig.colorbar(im, ax=list(axes[0]), label=label, shrink=0.8)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path


def _run_plot(result: Dict[str, Any], path: str) -> str:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    rep = result["representative"]
    runs = [r for r in result["runs"] if r["case"] == rep and r.get("series")]
    fig, axes = plt.subplots(4, 1, figsize=(8, 8.5), sharex=True)
    terrain = result["terrains"].get(rep, "")
    cross_y = _crease_y(result, rep)
    for r in runs:
        s = r["series"]
        t = s["t_s"]
        lab = "%s (%s)" % (r["arm"], r["class"])
        axes[0].plot(t, [float("nan") if v is None else v for v in s["margin_mm"]], label=lab)
        axes[1].plot(t, s["pitch_deg"], label=lab)
        axes[2].plot(t, s["roll_deg"], label=lab)
        axes[3].plot(t, [y - s["y_m"][0] for y in s["y_m"]], label=lab)
        if cross_y is not None:
            k = next((i for i, y in enumerate(s["y_m"]) if y >= cross_y), None)
            if k is not None:
                for ax in axes:
                    ax.axvline(t[k], ls=":", lw=0.8, color="grey")
    axes[0].set_ylabel("stability margin\n(true, mm)")
    axes[0].axhline(0.0, color="k", lw=0.5)
    axes[1].set_ylabel("pitch (deg)")
    axes[2].set_ylabel("roll (deg)")
    axes[3].set_ylabel("progress in y (m)")
    if runs and cross_y is not None:
        y0 = runs[0]["series"]["y_m"][0]
        axes[3].axhline(cross_y - y0, ls=":", lw=0.8, color="grey")
        goal = next((c.get("goal_y_m") for c in result["cases"] if c["name"] == rep), None)
        if goal is not None:
            axes[3].axhline(goal - y0, ls="--", lw=0.8, color="grey")
    axes[3].set_xlabel("time from the start of walking (s); dotted: body over the "
                       "crease / step, dashed: the goal line")
    axes[0].legend(fontsize=8)
    fig.suptitle("%s, seed %s, footholds %s, feet %s\n%s" % (
        rep, result["seeds"][0], result["footholds"], result["feet"], terrain), fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _crease_y(result: Dict[str, Any], name: str):
    return next((c.get("crease_y_m") for c in result["cases"] if c["name"] == name), None)


def plot(result: Dict[str, Any], folder: str, prefix: str = "sweep") -> List[str]:
    """Write the three PNGs into ``folder``; returns their paths."""
    os.makedirs(folder, exist_ok=True)
    ref = result.get("reference", {})

    def ref_text(arm: str) -> str:
        fit = (ref.get(arm) or {}).get("fit")
        return "flat: %.1f s + d / %.3f m/s" % (fit["t0_s"], fit["speed_mps"]) if fit else ""

    head = "footholds %s, feet %s, %d trial(s)" % (result["footholds"], result["feet"],
                                                   result["trials"])
    out = [
        _heat(result, os.path.join(folder, prefix + "_success.png"), _success,
              "success per case and arm (%s)\nfailures: S clean stop, U stop with a foot "
              "up, K stuck, E foot off the roof, F fell" % head,
              "RdYlGn", 0.0, 1.0, "success rate"),
        _heat(result, os.path.join(folder, prefix + "_crossing.png"), _ratio,
              "crossing time / time for the same distance on flat ground (%s)\n"
              "successful trials; target <= 1.15" % head, "RdYlGn_r", 0.85, 1.45, "crossing ratio",
              subtitle=ref_text),
    ]
    if any(r.get("series") for r in result["runs"]):
        out.append(_run_plot(result, os.path.join(folder, prefix + "_run.png")))
    return out
