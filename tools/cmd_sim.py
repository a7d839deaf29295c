"""``hexapod sim``: run the robot in the MuJoCo simulator, optionally record a video.

    hexapod sim --terrain pitch-6/12 --duration 30 [--video run.mp4] [--png out.png]
                [--seed N] [--no-realism] [--json]

The per-tick behaviour is a *driver* (``make_driver``): until the controller
is wired in, ``StandDriver`` holds the standing pose through the HAL (the
standing pose written every control period). The lead swaps ``make_driver``
for the real controller; the loop, logging, video and summary stay.
"""
import argparse
import json
import sys
import time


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


DRIVERS = ("stand", "tripod")


def make_driver(args: argparse.Namespace, cfg, sim):
    """The per-tick driver (swap here for the real controller).

    stand  -- hold the standing pose (default)
    tripod -- the open-loop tripod joint trajectory of ``hexapod bench sim``
    """
    name = getattr(args, "driver", "stand")
    if name == "tripod":
        from hexapod.tools.cmd_bench import TripodOpenLoop
        return TripodOpenLoop(cfg, sim)
    return StandDriver(cfg, sim)


def run_loop(cfg, sim, driver, duration: float, log=None, video=None, progress=None,
             dt: float = None) -> int:
    """Fixed-rate loop on the HAL clock: driver.tick, record, sleep_until. Returns ticks."""
    clock = sim.hal.clock
    dt = dt or cfg.dt
    t0 = clock.now()
    n = int(round(duration / dt))
    deadline = t0
    next_report = 5.0
    for k in range(n):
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


def _parse_terrain_params(items):
    params = {}
    for item in items or []:
        if "=" not in item:
            raise ValueError("--terrain-param expects KEY=VALUE, got %r" % item)
        k, v = item.split("=", 1)
        try:
            params[k] = float(v)
        except ValueError:
            params[k] = v
    return params


def register(sub: "argparse._SubParsersAction") -> None:
    p = sub.add_parser("sim", help="run the robot in the MuJoCo simulator")
    p.add_argument("--terrain", default="flat",
                   help="scene: flat, pitch-N/12, pitch-<A>deg, ridge, valley, flashing, rough "
                        "(default flat)")
    p.add_argument("--terrain-param", action="append", metavar="KEY=VALUE",
                   help="terrain parameter override, e.g. angle=30 (repeatable)")
    p.add_argument("--duration", type=float, default=10.0, help="simulated seconds (default 10)")
    p.add_argument("--seed", type=int, default=0, help="IMU noise / bias seed")
    p.add_argument("--initial", choices=("standing", "sitting"), default="standing")
    p.add_argument("--driver", choices=DRIVERS, default="stand",
                   help="what moves the joints: stand (hold the pose) or tripod (open-loop "
                        "joint trajectory); default stand")
    p.add_argument("--no-realism", action="store_true",
                   help="no quantisation, bus latency or IMU noise")
    p.add_argument("--video", metavar="PATH", help="write a video (.mp4 or .gif)")
    p.add_argument("--fps", type=int, default=30, help="video frame rate (default 30)")
    p.add_argument("--png", metavar="PATH", help="write a picture of the final state")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import os
    os.environ.setdefault("MUJOCO_GL", "egl")
    from hexapod.firmware_py.config import load_robot_config
    from hexapod.tools.cli import CommandError
    try:
        from hexapod.sim_hal import SimHal, make_terrain
        from hexapod.sim_hal.metrics import TruthLog, summarize
        import mujoco  # noqa: F401
    except ImportError as exc:
        raise CommandError("the simulator needs the 'sim' extra (pip install .[sim]): %s" % exc)
    if not args.duration > 0:
        raise CommandError("--duration must be > 0 s, got %g" % args.duration)
    cfg = load_robot_config(args.config)
    try:
        terrain = make_terrain(args.terrain, **_parse_terrain_params(args.terrain_param))
    except (ValueError, TypeError) as exc:
        raise CommandError(str(exc))
    sim = SimHal(cfg, terrain=terrain, seed=args.seed, realism=not args.no_realism,
                 initial=args.initial)
    driver = make_driver(args, cfg, sim)
    log = TruthLog()
    log.record(sim, force=True)
    video = sim.video_writer(args.video, fps=args.fps, width=640, height=480) if args.video else None
    quiet = args.json

    def progress(t, s):
        p = s.truth.body_position()
        print("  t=%5.1f s  body (%.3f, %.3f, %.3f) m  fallen=%s"
              % (t, p[0], p[1], p[2], s.truth.fallen()), file=sys.stderr)

    wall0 = time.perf_counter()
    try:
        run_loop(cfg, sim, driver, args.duration, log=log, video=video,
                 progress=None if (quiet or args.duration < 10) else progress)
    finally:
        if video is not None:
            video.close()
    wall = time.perf_counter() - wall0
    if args.png:
        sim.render_png(args.png)
    summary = summarize(log, terrain)
    summary.update(driver=getattr(driver, "name", type(driver).__name__), seed=args.seed,
                   realism=not args.no_realism, wall_s=round(wall, 3),
                   real_time_factor=round(args.duration / wall, 2) if wall > 0 else None,
                   video=args.video, png=args.png)
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        print("sim %s, %.1f s (%s driver), %.1fx real time"
              % (terrain.name, summary["duration_s"], summary["driver"],
                 summary["real_time_factor"] or 0))
        print("  fell: %s   body displacement %s mm" % (summary["fell"], summary["body_displacement_mm"]))
        if summary["driver"] == "stand":
            print("  creep (standing): body %.3f mm, feet %s mm"
                  % (summary["creep_mm"], summary["foot_creep_mm"]))
        print("  pitch %.2f..%.2f deg   roll %.2f..%.2f deg"
              % (summary["pitch_deg"]["min"], summary["pitch_deg"]["max"],
                 summary["roll_deg"]["min"], summary["roll_deg"]["max"]))
        if args.video:
            print("  video: %s" % args.video)
        if args.png:
            print("  png: %s" % args.png)
    sim.close()
    return 1 if summary["fell"] else 0
