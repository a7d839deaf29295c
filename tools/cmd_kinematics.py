"""``hexapod kinematics [--json]``: the standing pose per leg."""
import argparse
import json
import math


def register(sub: "argparse._SubParsersAction") -> None:
    p = sub.add_parser("kinematics", help="joint angles and foot positions of the standing pose")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.add_argument("--pose", nargs=3, type=float, metavar=("COXA", "FEMUR", "TIBIA"),
                   help="joint angles in degrees for every leg instead of the configured "
                        "standing pose (e.g. the vendor pose: --pose 0 -30 -15)")
    p.set_defaults(func=run)


def standing_report(cfg, pose_deg=None) -> dict:
    import numpy as np
    from hexapod.firmware_py import kinematics as kin
    from hexapod.tools.cli import CommandError
    if pose_deg is None:
        q = kin.standing_joint_angles(cfg)
    else:
        q = np.tile(np.radians(pose_deg), (6, 1))
        lim = cfg.joint_limits
        if np.any(q[0] < lim[:, 0]) or np.any(q[0] > lim[:, 1]):
            raise CommandError("--pose %s deg is outside the joint limits %s deg"
                               % (list(pose_deg), np.degrees(lim).round(1).tolist()))
    feet = kin.legs_fk(cfg, q)
    legs = []
    for leg, qi, foot in zip(cfg.geometry.legs, q, feet):
        legs.append({
            "leg": leg.index, "name": leg.name,
            "joint_angles_deg": [round(math.degrees(a), 4) for a in qi],
            "foot_mm": [round(float(v) * 1e3, 3) for v in foot],
            "foot_radius_mm": round(float(np.hypot(foot[0], foot[1])) * 1e3, 3),
        })
    return {
        "config": cfg.source,
        "pose": "configured standing pose" if pose_deg is None else "given",
        "frame": "body {c}: +x right, +y forward, +z up, origin at body centre, coxa plane",
        "ride_height_mm": round(float(-feet[:, 2].mean()) * 1e3, 3),
        "legs": legs,
    }


def run(args: argparse.Namespace) -> int:
    from hexapod.firmware_py.config import load_robot_config
    rep = standing_report(load_robot_config(args.config), args.pose)
    if args.json:
        print(json.dumps(rep, indent=2))
        return 0
    print("%s (%s), ride height %.1f mm" % (rep["pose"], rep["config"], rep["ride_height_mm"]))
    print("%-4s %-22s %-28s %s" % ("leg", "angles deg (c, f, t)", "foot mm (x, y, z)", "radius mm"))
    for leg in rep["legs"]:
        print("%-4s %-22s %-28s %.1f" % (
            leg["name"], " ".join("%6.1f" % a for a in leg["joint_angles_deg"]),
            " ".join("%8.1f" % v for v in leg["foot_mm"]), leg["foot_radius_mm"]))
    return 0
