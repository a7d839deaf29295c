"""``hexapod experiment sweep``: the generality sweep (``tools/sweep.py``).

    hexapod experiment sweep [--ridges 10,20,30,45] [--valleys 135,150,165,175]
                             [--steps -30,-20,-10,-5,5,10,20,30] [--roofs level,4/12]
                             [--crossings straight,oblique] [--trials 3]
                             [--arms ours,baseline] [--footholds plane|...]
                             [--feet clean|fsr|switch] [--timeout 25] [--jobs N]
                             [--out sweep.json] [--plots DIR] [--from sweep.json]

``none`` for a list leaves that kind out. A progress bar goes to stderr, the table (or
``--json``) to stdout; ``--out`` is rewritten atomically after every run (``complete:
true`` at the end); ``--plots`` writes the PNGs (``tools/sweep_plot.py``); ``--from``
re-tables and re-plots a saved result without running.
"""
import argparse
import json
from typing import Any, Callable, List


def _values(text: str, what: str) -> List[float]:
    if text.strip().lower() in ("none", ""):
        return []
    try:
        return [float(t) for t in text.split(",") if t.strip()]
    except ValueError:
        raise ValueError("%s: cannot read %r as a comma-separated list of numbers"
                         % (what, text)) from None


def _names(text: str, what: str) -> List[str]:
    items = [t.strip() for t in text.split(",") if t.strip()]
    if not items:
        raise ValueError("%s: empty list" % what)
    return items


def register(esub: "argparse._SubParsersAction", common: Callable[..., None],
             footholds: Callable[[argparse.ArgumentParser], None]) -> None:
    """The ``sweep`` subcommand (``common`` / ``footholds``: cmd_experiment's options)."""
    from hexapod.tools import experiment_choices as sw
    w = esub.add_parser("sweep", help="the generality sweep: ridges, valleys, steps up and "
                                      "down, level / 4/12, straight / oblique (issue 10)")
    common(w, 3)
    w.add_argument("--ridges", default=",".join("%g" % v for v in sw.DEFAULT_RIDGES),
                   help="ridge changes of direction, deg, 10..45 (default %(default)s)")
    w.add_argument("--valleys", default=",".join("%g" % v for v in sw.DEFAULT_VALLEYS),
                   help="valley dihedrals, deg, 135..175 (default %(default)s)")
    w.add_argument("--steps", default=",".join("%g" % v for v in sw.DEFAULT_STEPS),
                   help="step heights, mm, +-5..30, negative: down (default %(default)s)")
    w.add_argument("--roofs", default=",".join(sw.ROOFS),
                   help="level and/or 4/12: the approach face (default %(default)s)")
    w.add_argument("--crossings", default=",".join(sw.CROSSINGS),
                   help="straight and/or oblique (45 deg) (default %(default)s)")
    w.add_argument("--timeout", type=float, default=25.0,
                   help="simulated walking seconds before a run ends (default 25)")
    w.add_argument("--representative", default=sw.DEFAULT_REPRESENTATIVE,
                   help="the case whose trial-0 time series is plotted (default "
                        "%(default)s, else the first case)")
    w.add_argument("--plots", metavar="DIR", help="write the PNG plots here")
    w.add_argument("--from", dest="from_json", metavar="PATH",
                   help="do not run: table and plot a saved result")
    footholds(w)
    w.set_defaults(func=run)


def _run(args: argparse.Namespace) -> Any:
    from hexapod.firmware_py.config import load_robot_config
    from hexapod.sim_hal import apply_preset
    from hexapod.tools import experiments as ex
    from hexapod.tools import sweep as sw
    cfg = apply_preset(load_robot_config(args.config), args.sim_preset)
    cases = sw.make_cases(ridges=_values(args.ridges, "--ridges"),
                          valleys=_values(args.valleys, "--valleys"),
                          steps=_values(args.steps, "--steps"),
                          roofs=_names(args.roofs, "--roofs"),
                          crossings=_names(args.crossings, "--crossings"))
    return sw.sweep(cfg, cases, trials=args.trials, arms=ex.check_arms(_names(args.arms, "--arms")),
                    footholds=args.footholds, feet=args.feet, speed=args.speed,
                    timeout=args.timeout, seed=args.seed, jobs=args.jobs, out=args.out,
                    progress=None if args.quiet else sw.ProgressBar(),
                    representative=args.representative)


def run(args: argparse.Namespace) -> int:
    import os
    from hexapod.tools.cli import CommandError, require_sim
    from hexapod.tools import sweep as sw
    if args.out and not os.path.isdir(os.path.dirname(os.path.abspath(args.out))):
        raise CommandError("--out: folder of %s does not exist" % args.out)
    try:
        if args.from_json:
            with open(args.from_json, encoding="utf-8") as fh:
                result = json.load(fh)
        else:
            require_sim("the sweep")
            result = _run(args)
    except ValueError as exc:
        raise CommandError(str(exc)) from exc
    print(json.dumps(result, indent=2) if args.json else sw.format_table(result))
    if args.plots:
        from hexapod.tools.sweep_plot import plot
        for path in plot(result, args.plots):
            print("plot: %s" % path)
    if args.out and not args.json:
        print("results: %s" % args.out)
    return 0
