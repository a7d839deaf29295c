"""``hexapod experiment``: the paper's simulation experiments (``tools/experiments.py``).

    hexapod experiment slopes [--trials 5] [--pitches 2,4,6] [--distance 3.0]
                              [--speed 0.1] [--arms ours,baseline] [--seed 0]
                              [--json] [--out results.json]
    hexapod experiment transitions [--trials 10] [--terrains ridge,ridge-0/-30,...]
                                   [--timeout 25] [--speed 0.1] [--arms ours,baseline]
                                   [--footholds plane|contact|model|oracle|oracle-slope] [--seed 0]
                                   [--jobs N] [--sim-preset default|fast|legacy] [--json]
                                   [--feet clean|fsr|switch] [--out results.json]
    hexapod experiment sweep [...]   (the generality sweep: tools/sweep.py, cmd_sweep.py)
    hexapod experiment envelope [--trials 5] [--pitches 0,1,...,8] [--directions up,down,...]
                                [--gaits tripod] [--arms ours] [--walk heading|body]
                                [--distance 1.0] [--speed 0.1] [--yaw-rate 20]
                                [--stand-time 60] [--jobs N] [--out results.json]
                                [--png envelope.png] [--from results.json] [--json]
                                (issue 11: the rated envelope, ``tools/envelope.py``)

``--feet`` (every experiment): the foot sensor model of the simulated robot; ``clean``
(default) is the simulator's clean contacts, as ``hexapod sim`` without ``--feet``.

Progress (one line per run) goes to stderr, the table (or ``--json``) to
stdout; ``--out`` is rewritten atomically after every run, ``complete: true``
once the experiment has finished.
"""
import argparse
import json
import os
import sys

#: the Test 2 transitions (tools/experiments.TRANSITIONS, without importing the simulator)
TRANSITION_NAMES = ("ridge", "ridge-0/-30", "ridge-30/0", "ridge-30/-30", "valley", "flashing")


def _list(text: str, what: str, conv=str):
    items = [t.strip() for t in text.split(",") if t.strip()]
    if not items:
        raise ValueError("%s: empty list" % what)
    try:
        return [conv(t) for t in items]
    except ValueError:
        raise ValueError("%s: cannot read %r as a comma-separated list" % (what, text)) from None


def _common(p: argparse.ArgumentParser, trials: int) -> None:
    p.add_argument("--trials", type=int, default=trials,
                   help="trials per case and arm, seeds seed..seed+N-1 (default %d)" % trials)
    p.add_argument("--speed", type=float, default=0.1, help="walking speed, m/s (default 0.1)")
    p.add_argument("--arms", default="ours,baseline",
                   help="comma list of ours (fuzzy PD + Bezier), baseline (fixed PD + "
                        "semicircle), off (no posture control + semicircle); default "
                        "ours,baseline")
    p.add_argument("--seed", type=int, default=0, help="first seed (default 0)")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.add_argument("--out", metavar="PATH", help="also write the JSON result here (atomically)")
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    p.add_argument("--jobs", type=int, default=1,
                   help="processes (default 1); results do not depend on it")
    from hexapod.tools.experiment_choices import FEET
    p.add_argument("--feet", choices=FEET, default="clean",
                   help="foot sensor model: clean (default: the simulator's clean contacts, "
                        "as hexapod sim without --feet), fsr or switch (sim_hal/"
                        "foot_sensors.py, as hexapod sim --feet)")
    p.add_argument("--sim-preset", default="default",
                   help="simulator preset: default, fast (no servo lost motion), soft "
                        "(MuJoCo's soft friction: feet creep), legacy (the model before "
                        "issue #15); sim_hal/presets.py")


def _footholds(p: argparse.ArgumentParser) -> None:
    from hexapod.tools.experiment_choices import FOOTHOLD_SOURCES
    p.add_argument("--footholds", choices=tuple(FOOTHOLD_SOURCES), default="plane",
                   help="; ".join("%s: %s%s" % (k, v.help, " (default)" if k == "plane" else "")
                                  for k, v in FOOTHOLD_SOURCES.items()))


def register(sub: "argparse._SubParsersAction") -> None:
    p = sub.add_parser("experiment", help="run the paper's simulation experiments")
    esub = p.add_subparsers(dest="experiment", metavar="EXPERIMENT")
    s = esub.add_parser("slopes", help="paper Test 1: ascend roof pitches N/12")
    _common(s, 5)
    s.add_argument("--pitches", default="2,4,6", help="roof pitches N of N/12 (default 2,4,6)")
    s.add_argument("--distance", type=float, default=3.0,
                   help="distance to walk along the slope, m (default 3.0, the paper's; capped "
                        "to the platform's 2.1 m between start and goal lines)")
    s.set_defaults(func=run)
    t = esub.add_parser("transitions", help="paper Test 2: ridge, valley, flashing")
    _common(t, 10)
    t.add_argument("--terrains", default=",".join(TRANSITION_NAMES),
                   help="transitions to cross (default %s: every reading of the "
                        "ridge, sim_hal/terrain.py)" % ",".join(TRANSITION_NAMES))
    t.add_argument("--timeout", type=float, default=25.0,
                   help="simulated walking seconds before a run counts as not crossed "
                        "(default 25)")
    _footholds(t)
    t.set_defaults(func=run)
    from hexapod.tools import cmd_sweep
    cmd_sweep.register(esub, _common, _footholds)
    v = esub.add_parser("sensitivity", help="headline results across the simulator's "
                                            "plausible parameter range (tools/sensitivity.py)")
    v.add_argument("--trials", type=int, default=2, help="trials per case (default 2)")
    v.add_argument("--variants", default="all",
                   help="comma list of variant names (default all; see --list)")
    v.add_argument("--list", action="store_true", help="list the variants and exit")
    v.add_argument("--seed", type=int, default=0)
    v.add_argument("--jobs", type=int, default=1)
    v.add_argument("--out", metavar="PATH", help="write the JSON result here (atomically)")
    v.add_argument("--plots", metavar="DIR", help="write the sensitivity plots (PNG) here")
    v.add_argument("--report", metavar="PATH", help="write the markdown table here")
    v.add_argument("--quiet", action="store_true")
    v.add_argument("--from", dest="from_json", metavar="PATH",
                   help="do not run: re-analyse, report and plot a saved result")
    v.set_defaults(func=run_sensitivity)
    _register_envelope(esub)
    p.set_defaults(func=lambda args: (p.print_help(), 2)[1])


def _register_envelope(esub: "argparse._SubParsersAction") -> None:
    e = esub.add_parser("envelope", help="issue 11: the rated envelope, pitch x direction x "
                                         "gait (tools/envelope.py)")
    e.add_argument("--trials", type=int, default=5, help="seeds per cell (default 5)")
    e.add_argument("--seed", type=int, default=0, help="first seed (default 0)")
    e.add_argument("--pitches", default="0,1,2,3,4,5,6,7,8",
                   help="roof pitches N of N/12 (default 0..8)")
    e.add_argument("--directions", default="up,down,across-left,across-right,diag-up,"
                                           "diag-down,turn,stand",
                   help="comma list of up, down, across-left, across-right, diag-up, "
                        "diag-down, turn, stand (default all)")
    e.add_argument("--gaits", default="tripod", help="comma list of tripod, ripple, wave "
                                                     "(default tripod)")
    e.add_argument("--arms", default="ours", help="comma list of ours, baseline, off "
                                                  "(default ours)")
    e.add_argument("--walk", choices=("heading", "body"), default="heading",
                   help="heading: face the direction and walk forward (default); body: "
                        "face up the roof and walk the direction in the body frame")
    e.add_argument("--distance", type=float, default=1.0,
                   help="distance to make good along the direction, m (default 1.0)")
    e.add_argument("--speed", type=float, default=0.1, help="walking speed, m/s (default 0.1)")
    e.add_argument("--yaw-rate", type=float, default=20.0,
                   help="turning in place: yaw rate, deg/s; one full turn (default 20)")
    e.add_argument("--stand-time", type=float, default=60.0,
                   help="stand: seconds standing still with the controller (default 60)")
    e.add_argument("--friction", type=float, default=0.8, help="roof mu (default 0.8)")
    e.add_argument("--jobs", type=int, default=1, help="processes (default 1)")
    e.add_argument("--sim-preset", default="default", help="simulator preset (default)")
    e.add_argument("--out", metavar="PATH", help="write the JSON result here (atomically, "
                                                 "after every run)")
    e.add_argument("--png", metavar="PATH", help="write the heat-map picture here")
    e.add_argument("--from", dest="from_json", metavar="PATH",
                   help="do not run: table and picture of a saved result (cells "
                        "recomputed from its runs)")
    e.add_argument("--json", action="store_true", help="print the result as JSON")
    e.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    e.set_defaults(func=run_envelope)


def run(args: argparse.Namespace) -> int:
    from hexapod.firmware_py.config import load_robot_config
    from hexapod.tools.cli import CommandError, require_sim
    require_sim("the experiments")
    from hexapod.tools import experiments as ex
    if args.out:
        folder = os.path.dirname(os.path.abspath(args.out))
        if not os.path.isdir(folder):
            raise CommandError("--out: folder %s does not exist" % folder)
    from hexapod.sim_hal import apply_preset
    cfg = load_robot_config(args.config)
    progress = None if args.quiet else ex.print_progress
    try:
        arms = ex.check_arms(_list(args.arms, "--arms"))
        if args.trials < 1:
            raise ValueError("--trials must be >= 1, got %d" % args.trials)
        if args.jobs < 1:
            raise ValueError("--jobs must be >= 1, got %d" % args.jobs)
        cfg = apply_preset(cfg, args.sim_preset)
        if args.experiment == "slopes":
            pitches = _list(args.pitches, "--pitches", float)
            result = ex.slopes(cfg, trials=args.trials, pitches=pitches, distance=args.distance,
                               speed=args.speed, arms=arms, seed=args.seed, progress=progress,
                               out=args.out, jobs=args.jobs, feet=args.feet)
        else:
            terrains = _list(args.terrains, "--terrains")
            result = ex.transitions(cfg, trials=args.trials, terrains=terrains,
                                    speed=args.speed, timeout=args.timeout, arms=arms,
                                    seed=args.seed, progress=progress, out=args.out,
                                    footholds=args.footholds, jobs=args.jobs, feet=args.feet)
    except ValueError as exc:
        raise CommandError(str(exc)) from exc
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        print(ex.format_table(result))
        if args.out:
            print("results: %s" % args.out)
    sys.stdout.flush()
    return 0


def run_sensitivity(args: argparse.Namespace) -> int:
    from hexapod.firmware_py.config import load_robot_config
    from hexapod.tools.cli import CommandError, require_sim
    require_sim("the sensitivity experiment")
    from hexapod.tools import sensitivity as sv
    if args.list:
        for v in sv.VARIANTS:
            print("%-18s %-22s %s" % (v.name, v.parameter, v.label))
        return 0
    if args.trials < 1 or args.jobs < 1:
        raise CommandError("--trials and --jobs must be >= 1")
    cfg = load_robot_config(args.config)
    try:
        names = None if args.variants == "all" else _list(args.variants, "--variants")
        if args.from_json:
            with open(args.from_json, encoding="utf-8") as fh:
                result = sv.reanalyse(json.load(fh))
            if args.out:
                from hexapod.tools.experiments import write_json_atomic
                write_json_atomic(args.out, result)
        else:
            result = sv.sensitivity(cfg, variants=names, trials=args.trials, seed=args.seed,
                                    jobs=args.jobs, out=args.out,
                                    progress=None if args.quiet else sv.print_progress)
    except ValueError as exc:
        raise CommandError(str(exc)) from exc
    text = sv.format_report(result)
    print(text)
    if args.report:
        with open(args.report, "w", encoding="utf-8") as fh:
            fh.write(text + "\n")
    if args.plots:
        for path in sv.plot(result, args.plots):
            print("plot: %s" % path)
    return 0


def run_envelope(args: argparse.Namespace) -> int:
    from hexapod.firmware_py.config import load_robot_config
    from hexapod.tools.cli import CommandError, require_sim
    require_sim("the envelope experiment")
    from hexapod.tools import envelope as ev
    for path in (args.out, args.png):
        if path and not os.path.isdir(os.path.dirname(os.path.abspath(path))):
            raise CommandError("folder of %s does not exist" % path)
    try:
        if args.from_json:
            with open(args.from_json, encoding="utf-8") as fh:
                result = ev.reaggregate(json.load(fh))
            if args.out:
                from hexapod.tools.experiments import write_json_atomic
                write_json_atomic(args.out, result)
        else:
            if args.trials < 1 or args.jobs < 1:
                raise ValueError("--trials and --jobs must be >= 1")
            from hexapod.sim_hal import apply_preset
            cfg = apply_preset(load_robot_config(args.config), args.sim_preset)
            result = ev.envelope(
                cfg, pitches=_list(args.pitches, "--pitches", float),
                directions=_list(args.directions, "--directions"),
                gaits=_list(args.gaits, "--gaits"), arms=_list(args.arms, "--arms"),
                trials=args.trials, seed=args.seed, walk=args.walk, distance=args.distance,
                speed=args.speed, yaw_rate_dps=args.yaw_rate, stand_time=args.stand_time,
                friction=args.friction, jobs=args.jobs, out=args.out,
                progress=None if args.quiet else ev.print_progress)
    except ValueError as exc:
        raise CommandError(str(exc)) from exc
    if args.png:
        from hexapod.tools import envelope_plot
        envelope_plot.plot(result, args.png)
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        from hexapod.tools import envelope_plot
        print(envelope_plot.format_table(result))
        for label, path in (("results", args.out), ("picture", args.png)):
            if path:
                print("%s: %s" % (label, path))
    sys.stdout.flush()
    return 0
