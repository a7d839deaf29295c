"""``hexapod bench <what>``: speed benchmarks with JSON output.

Subcommands are registered by small functions, one per benchmark
(``_register_sim`` here; ``tick`` and ``bus`` may be added beside it). Timing
belongs here, never in unit tests.

``hexapod bench sim [--duration S] [--terrain T] [--json]``: simulated
seconds per wall second on one core, closed loop through the HAL (a control
tick every ``cfg.dt``: IMU read, full servo update, ``sleep_until``), for
standing and for walking. Walking uses an **open-loop tripod joint
trajectory** until the controller is wired in (the JSON says which).
"""
import argparse
import json
import time


def register(sub: "argparse._SubParsersAction") -> None:
    p = sub.add_parser("bench", help="speed benchmarks (JSON output)")
    bsub = p.add_subparsers(dest="bench_command", metavar="BENCH")
    _register_sim(bsub)
    from .bench_tick import register_tick   # controller step timing (issue 4)
    register_tick(bsub)
    __import__("hexapod.tools.bench_bus", fromlist=["register"]).register(bsub)   # bench bus
    from .bench_kinematics import register as register_ik   # all-legs IK (issue 2)
    register_ik(bsub)
    __import__("hexapod.tools.bench_feet", fromlist=["register"]).register(bsub)  # bench feet
    from .bench_loop import register as register_loop       # the service loop (issue 12)
    register_loop(bsub)
    from .bench_faults import register as register_faults   # fault injection (issue 12)
    register_faults(bsub)
    p.set_defaults(func=lambda args: (p.print_help(), 2)[1])


# --------------------------------------------------------------------------- sim

def _register_sim(bsub: "argparse._SubParsersAction") -> None:
    s = bsub.add_parser("sim", help="simulator speed: sim seconds per wall second")
    s.add_argument("--duration", type=float, default=20.0,
                   help="simulated seconds per case (default 20)")
    s.add_argument("--terrain", default="flat", help="scene for the walking case (default flat)")
    s.add_argument("--stand-terrain", default="pitch-6/12",
                   help="scene for the standing case (default pitch-6/12)")
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--sim-preset", default="default",
                   help="simulator preset: default, fast (no servo lost motion), soft "
                        "(MuJoCo's soft friction: feet creep), legacy (the model before "
                        "issue #15); sim_hal/presets.py")
    s.add_argument("--json", action="store_true", help="JSON output")
    s.set_defaults(func=run_sim)


def _time_case(cfg, terrain: str, driver_factory, duration: float, seed: int) -> dict:
    from hexapod.sim_hal import SimHal
    from hexapod.tools.sim_runs import run_loop
    sim = SimHal(cfg, terrain=terrain, seed=seed, realism=True)
    driver = driver_factory(cfg, sim)
    p0 = sim.truth.body_position()
    w0, c0 = time.perf_counter(), time.process_time()
    run_loop(cfg, sim, driver, duration)
    wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    p1 = sim.truth.body_position()
    return {
        "terrain": terrain,
        "driver": driver.name,
        "sim_s": round(sim.time, 4),
        "wall_s": round(wall, 4),
        "cpu_s": round(cpu, 4),
        "sim_s_per_wall_s": round(sim.time / wall, 2),
        "sim_s_per_cpu_s": round(sim.time / cpu, 2) if cpu > 0 else None,
        "physics_steps": sim.steps,
        "fell": sim.truth.fallen(),
        "forward_progress_m": round(float(p1[1] - p0[1]), 4),
    }


def _time_controller(cfg, terrain: str, duration: float, seed: int) -> dict:
    """Closed loop with the real controller (service.loop.run): arm, stand, walk at 0.1 m/s."""
    from hexapod.firmware_py.service import loop
    from hexapod.firmware_py.commands import Command
    from hexapod.sim_hal import SimHal
    sim = SimHal(cfg, terrain=terrain, seed=seed, realism=True)
    p0 = sim.truth.body_position()
    t0 = sim.time
    w0, c0 = time.perf_counter(), time.process_time()
    st = loop.run(sim.hal, cfg, lambda t: Command(vy=0.1), duration)
    wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    p1 = sim.truth.body_position()
    sim_s = sim.time - t0
    return {
        "terrain": terrain,
        "driver": "controller (firmware_py.service.loop.run, Command(vy=0.1))",
        "sim_s": round(sim_s, 4),
        "wall_s": round(wall, 4),
        "cpu_s": round(cpu, 4),
        "sim_s_per_wall_s": round(sim_s / wall, 2),
        "sim_s_per_cpu_s": round(sim_s / cpu, 2) if cpu > 0 else None,
        "physics_steps": sim.steps,
        "fell": sim.truth.fallen(),
        "forward_progress_m": round(float(p1[1] - p0[1]), 4),
        "final_state": getattr(st, "final_state", None),
    }


def run_sim(args: argparse.Namespace) -> int:
    import os
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    from hexapod.firmware_py.config import load_robot_config
    from hexapod.tools.cli import CommandError, require_sim
    require_sim("bench sim")
    import mujoco
    from hexapod.sim_hal import SimParams
    from hexapod.tools.sim_runs import StandDriver, TripodOpenLoop
    if not args.duration > 0:
        raise CommandError("--duration must be > 0 s, got %g" % args.duration)
    from hexapod.sim_hal import apply_preset
    from hexapod.sim_hal.model import solver_name
    cfg = load_robot_config(args.config)
    p = SimParams()
    try:
        cfg = apply_preset(cfg, args.sim_preset)
        stand = _time_case(cfg, args.stand_terrain, StandDriver, args.duration, args.seed)
        walk = _time_case(cfg, args.terrain, TripodOpenLoop, args.duration, args.seed)
    except ValueError as exc:
        raise CommandError(str(exc)) from exc
    closed = _time_controller(cfg, args.terrain, args.duration, args.seed)
    rep = {
        "benchmark": "sim",
        "mujoco": mujoco.__version__,
        "sim_preset": args.sim_preset,
        "solver": solver_name(cfg, p),
        "timestep_s": p.timestep,
        "integrator": p.integrator,
        "cone": p.cone,
        "impratio": p.impratio,
        "control_rate_hz": cfg.loop_rate_hz,
        "realism": True,
        "single_core": True,
        "target_sim_s_per_wall_s": 25.0,
        "standing": stand,
        "walking": walk,
        "walking_controller": closed,
        "note": "'walking' drives an open-loop tripod joint trajectory through the HAL (physics "
                "cost only); 'walking_controller' runs the real controller closed loop "
                "(arm, stand up, walk at 0.1 m/s), sim time including the stand-up",
    }
    if args.json:
        print(json.dumps(rep, indent=2))
    else:
        for k in ("standing", "walking", "walking_controller"):
            c = rep[k]
            print("%-18s %-12s %6.1f sim s / wall s  (%.1f s in %.2f s wall, fell=%s)"
                  % (k, c["terrain"], c["sim_s_per_wall_s"], c["sim_s"], c["wall_s"], c["fell"]))
        print(rep["note"])
    return 0
