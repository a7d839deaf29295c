"""``hexapod bench tick [--ticks N] [--json]``: compute time of one full controller step.

One step = attitude update + supervisor + state machine + gait + stability
margin + posture (fuzzy PD) + body-pose IK for the 18 joints
(``firmware_py.controller.step``), timed with ``time.perf_counter`` around the
call only. Inputs are synthetic and deterministic: the robot is armed and
stood up on a level, still IMU, then walks at 0.1 m/s while the IMU reports a
constant slope (``--slope-deg``, default 10: the posture controller is active)
with seeded noise. Target: p99 <= 0.5 ms on the dev machine.

``--touchdown``: with touch-down detection on (``firmware_py/touchdown.py``) on
flat ground: a foot's contact closes when it was commanded down to the stance
plane (every touch-down finds the ground after the short probe it takes).
``--ground-model``: the same with the ground model on (``firmware_py/ground_model.py``;
implies ``--touchdown``): its odometry, touch-down evidence and expectations every tick.
"""
import argparse
import json
import math
import time


def register_tick(bsub: "argparse._SubParsersAction") -> None:
    t = bsub.add_parser("tick", help="controller step compute time (median, p99)")
    t.add_argument("--ticks", type=int, default=20000, help="walking ticks to time (default 20000)")
    t.add_argument("--slope-deg", type=float, default=10.0,
                   help="IMU-reported body pitch while walking (default 10)")
    t.add_argument("--controller", choices=("fuzzy", "baseline", "off"), default=None)
    t.add_argument("--swing", choices=("bezier", "semicircle"), default=None)
    t.add_argument("--touchdown", action="store_true",
                   help="with touch-down detection and synthetic foot contacts")
    t.add_argument("--ground-model", action="store_true",
                   help="with the ground model as well (implies --touchdown)")
    t.add_argument("--json", action="store_true", help="JSON output")
    t.set_defaults(func=run_tick)


def measure(cfg, ticks: int = 20000, slope_deg: float = 10.0, controller=None, swing=None,
            progress=None, touchdown: bool = False, ground_model: bool = False) -> dict:
    import numpy as np
    from hexapod.firmware_py import controller as ctl
    from hexapod.firmware_py.commands import Command
    from hexapod.hal.types import ImuSample
    g = 9.80665
    rng = np.random.default_rng(0)
    touchdown = touchdown or ground_model
    if touchdown:
        cfg = cfg.with_touchdown(enabled=True)
    if ground_model:
        cfg = cfg.with_ground_model(enabled=True)

    def contacts(s):
        # flat ground: a foot touches when last commanded at (or below) the stance plane
        return s.td.last <= 0.5e-3 if touchdown else None
    s = ctl.init_controller(cfg, controller=controller, swing=swing)
    dt = cfg.dt
    t = 0.0
    cmd = Command(mode="arm", t=0.0)
    for _ in range(int(60.0 / dt)):            # arm and stand up (bounded)
        t += dt
        level = ImuSample(t=t, accel=np.array([0.0, 0.0, g]), gyro=np.zeros(3))
        rec = ctl.step(s, ctl.Sample(t=t, imu=level, voltage=8.0, joints=s.params.q_sit,
                                           contacts=contacts(s)), cmd, dt)
        if rec.state == "ready":
            break
    else:
        raise RuntimeError("bench tick: the controller did not reach 'ready' (state %s, faults %s)"
                           % (rec.state, rec.faults))
    a = math.radians(slope_deg)
    acc = np.array([0.0, g * math.sin(a), g * math.cos(a)])    # nose up: gravity has +y
    noise_a = rng.normal(0.0, 0.05, (ticks, 3))
    noise_g = rng.normal(0.0, 0.002, (ticks, 3))
    samples = [ImuSample(t=t + (k + 1) * dt, accel=acc + noise_a[k], gyro=noise_g[k])
               for k in range(ticks)]
    times = np.empty(ticks)
    perf = time.perf_counter
    states = {}
    margin_min = math.inf
    for k in range(ticks):
        t += dt
        smp = ctl.Sample(t=t, imu=samples[k], voltage=8.0, contacts=contacts(s))
        walk = Command(vy=0.1, t=t)          # a live source: a fresh command every tick
        c0 = perf()
        rec = ctl.step(s, smp, walk, dt)
        times[k] = perf() - c0
        states[rec.state] = states.get(rec.state, 0) + 1
        margin_min = min(margin_min, rec.margin)
        if progress is not None and k and k % 5000 == 0:
            progress(k)
    us = times * 1e6
    return {
        "benchmark": "controller step (attitude + supervisor + gait + margin + posture + IK)",
        "ticks": ticks, "slope_deg": slope_deg,
        "controller": s.params.cfg.posture.controller, "swing": s.gp.swing, "gait": s.gp.kind,
        "touchdown": bool(touchdown), "ground_model": bool(ground_model),
        "median_us": round(float(np.median(us)), 2),
        "p99_us": round(float(np.percentile(us, 99)), 2),
        "p999_us": round(float(np.percentile(us, 99.9)), 2),
        "max_us": round(float(us.max()), 2), "mean_us": round(float(us.mean()), 2),
        "target_p99_us": 500.0, "ok": bool(np.percentile(us, 99) <= 500.0),
        "states": states, "final_comp_rx_deg": round(math.degrees(s.pose.tilt_rx), 3),
        "margin_min_mm": round(margin_min * 1e3, 2),
    }


def run_tick(args: argparse.Namespace) -> int:
    import sys
    from hexapod.firmware_py.config import load_robot_config
    cfg = load_robot_config(args.config)
    if args.ticks < 100:
        print("hexapod bench tick: --ticks must be >= 100, got %d" % args.ticks, file=sys.stderr)
        return 2
    prog = None if args.json else (lambda k: print("  %d ticks ..." % k, file=sys.stderr))
    rep = measure(cfg, args.ticks, args.slope_deg, args.controller, args.swing, prog,
                  touchdown=args.touchdown, ground_model=args.ground_model)
    if args.json:
        print(json.dumps(rep, indent=2))
    else:
        print("controller step over %d walking ticks: median %.1f us, p99 %.1f us, max %.1f us "
              "(target p99 <= 500 us: %s)" % (rep["ticks"], rep["median_us"], rep["p99_us"],
                                              rep["max_us"], "ok" if rep["ok"] else "MISSED"))
    return 0
