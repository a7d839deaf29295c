"""Issue 11 measurements: the safe actions on a roof, and slip detection (JSON).

    python -m hexapod.tools.roof_safety actions [--terrain pitch-7/12 ...] [--seeds 0 1 2] [--json]
    python -m hexapod.tools.roof_safety slip [--seeds 0 1 2] [--json]

``actions``: the robot stands (or walks up at 0.05 m/s, ``walk_*``) on a roof; 3 s
after ready a safe action is forced -- ``hold`` (fault ``margin`` latched: HOLD),
``crouch`` (``tilt_high`` latched: CROUCH), ``sit`` (the operator's sit) -- and the
sim's ground truth gives, over the next 8 s, how far the body went down the roof
(the largest increase of its distance to the ridge, mm) and how far the feet
moved. ``none`` is standing on, for the creep of the physics itself. The script
uses only what main had before issue 11 (``state.sup.latch``), so run by path
with ``PYTHONPATH`` at an older checkout it measures the "before" numbers.

``slip``: normal walks and stands (false alarms: the Test 1 slopes, the
transitions, across, stops) and roofs whose friction drops under a standing or
walking robot (``geom_friction`` of the roof set at ``t_switch``): when the fault
``slip`` came, the true slide onset (body velocity against the commanded one,
along the fall line, filtered over 0.1 s, above 0.05 m/s) and the delay.
"""
import argparse
import json
import math
import sys
from typing import Any, Dict, List, Optional

import numpy as np

ACTIONS = ("none", "hold", "crouch", "sit", "walk_hold", "walk_sit")


def _uphill(terrain: str) -> np.ndarray:
    rise = float(terrain.split("-")[1].split("/")[0])
    th = math.atan2(rise, 12.0)
    return np.array([0.0, math.cos(th), math.sin(th)])      # the roofs rise along +y


def run_action(cfg, terrain: str, action: str, seed: int = 0, t_force: float = 3.0,
               t_after: float = 8.0) -> Dict[str, Any]:
    from hexapod.firmware_py.commands import Command
    from hexapod.firmware_py.service import loop
    from hexapod.sim_hal import SimHal
    sim = SimHal(cfg, terrain=terrain, seed=seed, realism=True, initial="standing")
    up = _uphill(terrain)
    st: Dict[str, Any] = {"states": [], "down": 0.0}
    kind = action.replace("walk_", "")

    def on_tick(rec, state):
        if rec.state == "ready" and "t0" not in st:
            st["t0"] = rec.t
        if "t0" not in st:
            return
        if rec.t - st["t0"] >= t_force and "p" not in st:
            st["p"], st["f"] = sim.truth.body_position().copy(), sim.truth.foot_positions().copy()
            if kind in ("hold", "crouch"):
                state.sup.latch("margin" if kind == "hold" else "tilt_high", "forced")
        if "p" in st:
            st["states"].append(rec.state)
            st["down"] = max(st["down"], -float((sim.truth.body_position() - st["p"]) @ up))
            st["faults"] = rec.faults

    def source(t):
        if kind == "sit" and t >= t_force:
            return Command(mode="sit")
        return Command(vy=0.05) if action.startswith("walk_") else Command()
    loop.run(sim.hal, cfg, source, t_force + t_after, on_tick=on_tick)
    if "p" not in st:
        return {"terrain": terrain, "action": action, "seed": seed, "stood_up": False}
    while sim.hal.clock.now() - st["t0"] < t_force + t_after:    # disarmed: the physics goes on
        sim.step_seconds(0.1)
        st["down"] = max(st["down"], -float((sim.truth.body_position() - st["p"]) @ up))
    moved = np.linalg.norm(sim.truth.foot_positions() - st["f"], axis=1)
    order = [x for i, x in enumerate(st["states"]) if i == 0 or st["states"][i - 1] != x]
    return {"terrain": terrain, "action": action, "seed": seed, "stood_up": True,
            "body_downhill_max_mm": round(st["down"] * 1e3, 1),
            "feet_moved_max_mm": round(float(moved.max()) * 1e3, 1),
            "states": order, "faults": list(st.get("faults", ())),
            "fell": bool(sim.truth.fallen())}


#: (terrain, vx, vy, seconds, friction after t_switch or None, t_switch, stop walking at)
SLIP_CASES = (
    [(t, 0.0, 0.1, 12.0, None, None, None) for t in
     ("flat", "pitch-2/12", "pitch-4/12", "pitch-6/12", "ridge", "ridge-30/0", "ridge-0/-30",
      "valley", "flashing")]
    + [("pitch-4/12", 0.1, 0.0, 6.0, None, None, None),          # across (the roof is 2 m wide)
       ("pitch-4/12", 0.0, 0.1, 8.0, None, None, 3.0), ("pitch-6/12", 0.0, 0.1, 8.0, None, None, 3.0),
       ("pitch-7/12", 0.0, 0.1, 8.0, None, None, 3.0), ("valley", 0.0, 0.1, 10.0, None, None, 4.0)]
    + [(t, 0.0, 0.0, 10.0, None, None, None) for t in ("pitch-6/12", "pitch-7/12", "pitch-8/12")]
    + [("pitch-2/12", 0.0, 0.0, 9.0, 0.15, 5.0, None), ("pitch-4/12", 0.0, 0.0, 9.0, 0.3, 5.0, None),
       ("pitch-6/12", 0.0, 0.0, 9.0, 0.45, 5.0, None), ("pitch-6/12", 0.0, 0.0, 9.0, 0.48, 5.0, None),
       ("pitch-7/12", 0.0, 0.0, 9.0, 0.55, 5.0, None), ("pitch-7/12", 0.0, 0.0, 9.0, 0.58, 5.0, None),
       ("pitch-4/12", 0.0, 0.1, 6.0, 0.3, 3.0, None), ("pitch-6/12", 0.0, 0.1, 6.0, 0.45, 3.0, None)])


def run_slip(cfg, terrain: str, vx: float, vy: float, seconds: float, mu: Optional[float],
             t_switch: Optional[float], stop: Optional[float], seed: int) -> Dict[str, Any]:
    from hexapod.firmware_py import attitude
    from hexapod.firmware_py.commands import Command
    from hexapod.firmware_py.service import loop
    from hexapod.sim_hal import SimHal
    sim = SimHal(cfg, terrain=terrain, seed=seed, realism=True, initial="standing")
    m = sim.model
    roof = [i for i in range(m.ngeom) if m.geom_priority[i] == 1]
    st: Dict[str, Any] = {"t0": None, "slip": None, "onset": None, "res": 0.0, "d": 0.0, "ds": 0.0}

    def on_tick(rec, s):
        if st["t0"] is None and rec.state == "ready":
            st["t0"] = rec.t
        if st["t0"] is None:
            return
        t = rec.t - st["t0"]
        if mu is not None and t_switch is not None and t >= t_switch and "sw" not in st:
            for i in roof:
                m.geom_friction[i, 0] = mu
            st["sw"] = t
        st["d"], st["ds"] = max(st["d"], s.slip.dist), max(st["ds"], s.slip.dist_still)
        if "slip" in rec.faults and st["slip"] is None:
            st["slip"] = t
        dx, dy, dz, h = s.support.fall_line
        if h > 0.03 and (t_switch is None or t >= t_switch):
            rot = attitude.rotation(s.att)
            vc = rot @ np.array([s.gs.vx, s.gs.vy, 0.0])
            r = float((sim.truth.body_velocity() - vc) @ (rot @ np.array([dx, dy, dz])))
            st["res"] += (r - st["res"]) * 0.1
            if st["onset"] is None and st["res"] > 0.05:
                st["onset"] = t

    def source(t):
        return Command() if stop is not None and t > stop else Command(vx=vx, vy=vy)
    loop.run(sim.hal, cfg, source, seconds, on_tick=on_tick)
    delay = None if st["slip"] is None or st["onset"] is None else round(st["slip"] - st["onset"], 2)
    return {"terrain": terrain, "twist": [vx, vy], "stop_at": stop, "seed": seed,
            "friction_after": mu, "t_switch": t_switch,
            "slip_at": None if st["slip"] is None else round(st["slip"], 2),
            "true_onset": None if st["onset"] is None else round(st["onset"], 2),
            "delay_s": delay, "travel_max_mm": round(st["d"] * 1e3, 1),
            "travel_still_max_mm": round(st["ds"] * 1e3, 1), "fell": bool(sim.truth.fallen())}


def _main(argv: Optional[List[str]] = None) -> int:
    from hexapod.firmware_py.config import load_robot_config
    ap = argparse.ArgumentParser(prog="roof_safety", description=__doc__.split("\n")[0])
    ap.add_argument("what", choices=("actions", "slip"))
    ap.add_argument("--terrain", nargs="*", default=["pitch-6/12", "pitch-7/12", "pitch-8/12"])
    ap.add_argument("--actions", nargs="*", default=list(ACTIONS))
    ap.add_argument("--seeds", nargs="*", type=int, default=[0, 1, 2])
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    cfg = load_robot_config()
    rows = []
    if a.what == "actions":
        for t in a.terrain:
            for act in a.actions:
                for seed in a.seeds:
                    rows.append(run_action(cfg, t, act, seed=seed))
                    if not a.json:
                        print(json.dumps(rows[-1]), flush=True)
    else:
        for seed in a.seeds:
            for case in SLIP_CASES:
                rows.append(run_slip(cfg, *case, seed=seed))
                if not a.json:
                    print(json.dumps(rows[-1]), flush=True)
    if a.json:
        print(json.dumps({"measure": a.what, "rows": rows}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(_main())
