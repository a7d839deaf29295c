"""``hexapod config check [PATH]``: validate a robot config file."""
import argparse


def register(sub: "argparse._SubParsersAction") -> None:
    p = sub.add_parser("config", help="robot configuration")
    csub = p.add_subparsers(dest="config_command", metavar="ACTION")
    check = csub.add_parser("check", help="validate a config file and summarise it")
    check.add_argument("path", nargs="?", default=None,
                       help="config file (default: --config, $HEXAPOD_CONFIG or the packaged one)")
    check.set_defaults(func=run_check)
    p.set_defaults(func=lambda args: (p.print_help(), 2)[1])


def run_check(args: argparse.Namespace) -> int:
    from hexapod.firmware_py.config import load_robot_config
    cfg = load_robot_config(args.path or args.config)
    g = cfg.geometry
    print("%s: OK" % cfg.source)
    print("  robot %s: links %.2f / %.2f / %.2f mm (+%.1f mm coxa axis offset), "
          "mass %.2f kg, loop %.0f Hz, gait %s/%s, posture %s"
          % (cfg.name, g.coxa * 1e3, g.femur * 1e3, g.tibia * 1e3, g.coxa_axis_offset * 1e3,
             cfg.mass.total, cfg.loop_rate_hz, cfg.gait.type, cfg.gait.swing,
             cfg.posture.controller))
    print("  calibration file: %s" % cfg.calibration_path)
    return 0
