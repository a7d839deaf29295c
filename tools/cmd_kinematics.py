"""``hexapod kinematics [--json]``: the standing pose per leg."""
import argparse
import json
import math


def register(sub: "argparse._SubParsersAction") -> None:
    p = sub.add_parser("kinematics", help="joint angles and foot positions of the standing pose")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.set_defaults(func=run)


def standing_report(cfg) -> dict:
    import numpy as np
    from hexapod.firmware_py import kinematics as kin
    q = kin.standing_joint_angles(cfg)
    feet = kin.standing_feet(cfg)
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
        "frame": "body {c}: +x right, +y forward, +z up, origin at body centre, coxa plane",
        "ride_height_mm": round(float(-feet[:, 2].mean()) * 1e3, 3),
        "legs": legs,
    }


def run(args: argparse.Namespace) -> int:
    from hexapod.firmware_py.config import load_robot_config
    rep = standing_report(load_robot_config(args.config))
    if args.json:
        print(json.dumps(rep, indent=2))
        return 0
    print("standing pose (%s), ride height %.1f mm" % (rep["config"], rep["ride_height_mm"]))
    print("%-4s %-22s %-28s %s" % ("leg", "angles deg (c, f, t)", "foot mm (x, y, z)", "radius mm"))
    for leg in rep["legs"]:
        print("%-4s %-22s %-28s %.1f" % (
            leg["name"], " ".join("%6.1f" % a for a in leg["joint_angles_deg"]),
            " ".join("%8.1f" % v for v in leg["foot_mm"]), leg["foot_radius_mm"]))
    return 0
