"""Benchmark of the kinematics used every tick: all-legs IK and FK/IK round-trip error.

Run: ``hexapod bench ik --json`` (or ``python -m hexapod.tools.bench_kinematics``).
Prints JSON: median / p99 time of one all-legs ``legs_ik`` call in microseconds,
and the worst FK->IK->FK round-trip error over random joint-limited poses.
"""
import json
import sys
import time
from typing import Optional

import numpy as np


def run_ik_bench(cfg, calls: int = 20000, poses: int = 20000, seed: int = 0) -> dict:
    from hexapod.firmware_py import kinematics as kin
    rng = np.random.default_rng(seed)
    lim = cfg.joint_limits
    q = rng.uniform(lim[:, 0], lim[:, 1], size=(poses, 6, 3))
    worst = 0.0
    for qi in q:
        feet = kin.legs_fk(cfg, qi)
        res = kin.legs_ik(cfg, feet)
        worst = max(worst, float(np.linalg.norm(kin.legs_fk(cfg, res.angles) - feet, axis=1).max()))
    feet = kin.standing_feet(cfg)
    jitter = rng.uniform(-0.02, 0.02, size=(calls, 6, 3))
    times = np.empty(calls)
    for i in range(calls):
        target = feet + jitter[i]
        t0 = time.perf_counter()
        kin.legs_ik(cfg, target)
        times[i] = time.perf_counter() - t0
    return {
        "benchmark": "kinematics",
        "python": sys.version.split()[0],
        "numpy": np.__version__,
        "legs_ik_calls": calls,
        "legs_ik_median_us": round(float(np.median(times)) * 1e6, 2),
        "legs_ik_p99_us": round(float(np.percentile(times, 99)) * 1e6, 2),
        "round_trip_poses": poses,
        "round_trip_max_error_m": worst,
        "seed": seed,
    }


def register(bsub) -> None:
    p = bsub.add_parser("ik", help="all-legs IK time and FK/IK round-trip error")
    p.add_argument("--calls", type=int, default=20000, help="timed legs_ik calls")
    p.add_argument("--poses", type=int, default=20000, help="random poses for the round trip")
    p.add_argument("--json", action="store_true", help="JSON output (the default format)")
    p.set_defaults(func=_run)


def _run(args) -> int:
    from hexapod.firmware_py.config import load_robot_config
    print(json.dumps(run_ik_bench(load_robot_config(args.config), args.calls, args.poses),
                     indent=2))
    return 0


def main(argv: Optional[list] = None) -> int:
    from hexapod.firmware_py.config import load_robot_config
    print(json.dumps(run_ik_bench(load_robot_config()), indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
