"""Closed-loop walking numbers for the controller report (dev tool, needs mujoco).

    MUJOCO_GL=egl python -m hexapod.tools.walk_report [--json]

Runs ``firmware_py.loop.run`` on the MuJoCo HAL (arm, stand up, walk at
0.1 m/s) on flat, 4/12 (fuzzy + Bezier, baseline + semicircle) and 6/12 and
prints distance made good along the roof, lateral drift, and the minimum
stability margin: the controller's estimate and a ground-truth one (true foot
positions of the feet the gait has in stance, true CoG, along world gravity).
``hexapod sim --json`` is the general tool once the controller is wired in.
"""
import argparse
import json
import math
import sys

CASES = [("flat", 12.0, None, None), ("pitch-4/12", 14.0, None, None),
         ("pitch-4/12", 14.0, "baseline", "semicircle"), ("pitch-6/12", 14.0, None, None)]


def run_case(cfg, terrain, seconds, controller=None, swing=None, speed=0.1, seed=0):
    import numpy as np
    from hexapod.firmware_py import loop, stability
    from hexapod.firmware_py.commands import Command
    from hexapod.sim_hal import SimHal
    sim = SimHal(cfg, terrain=terrain, seed=seed, realism=True, initial="standing")
    est, true, pos = [], [], []

    def on_tick(rec, state):
        if rec["state"] == "walking":
            est.append(rec["margin"])
            pos.append(sim.truth.body_position().copy())
            true.append(stability.stability_margin(sim.truth.foot_positions(), rec["stance"],
                                                   np.eye(3), sim.truth.cog()))
    st = loop.run(sim.hal, cfg, lambda t: Command(vy=speed), seconds, on_tick=on_tick,
                  controller=controller, swing=swing)
    p = np.array(pos)
    d = p[-1] - p[0]
    return {
        "terrain": terrain, "controller": controller or cfg.posture.controller,
        "swing": swing or cfg.gait.swing, "walk_s": seconds, "speed_mps": speed,
        "distance_along_roof_m": round(math.hypot(d[1], d[2]), 4),
        "lateral_m": round(float(d[0]), 4),
        "margin_min_est_mm": round(min(est) * 1e3, 2),
        "margin_min_true_mm": round(min(true) * 1e3, 2),
        "fell": bool(sim.truth.fallen()), "faults": list(st.faults), "overruns": st.overruns,
        "final_state": st.final_state,
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m hexapod.tools.walk_report")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--config", default=None)
    args = ap.parse_args(argv)
    from hexapod.firmware_py.config import load_robot_config
    cfg = load_robot_config(args.config)
    rows = []
    for terrain, secs, ctrl, swing in CASES:
        r = run_case(cfg, terrain, secs, ctrl, swing)
        rows.append(r)
        if not args.json:
            print("%-11s %-8s %-10s %4.0f s: %.3f m along the roof, lateral %+.3f m, margin min "
                  "est %.1f / true %.1f mm, fell %s, faults %s"
                  % (r["terrain"], r["controller"], r["swing"], secs, r["distance_along_roof_m"],
                     r["lateral_m"], r["margin_min_est_mm"], r["margin_min_true_mm"], r["fell"],
                     r["faults"]))
            sys.stdout.flush()
    if args.json:
        print(json.dumps(rows, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
