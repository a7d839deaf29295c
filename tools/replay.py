"""Replay a recorded run through the pure controller step (``hexapod replay LOG``).

Logs written by ``hexapod run`` (robot or emulator) and ``hexapod sim --log``
carry, for every tick, the controller's inputs (``input``: the IMU sample,
bus status, read-back joints, battery, the command and dt) and its output
(``targets``). Replay rebuilds a controller from the config and feeds it the
recorded inputs, tick by tick, with no HAL at all:

* same config and controller: the targets must match the recording exactly
  (the step is deterministic) -- a check that what runs on the robot is what
  the tests test, and a way to step through a field incident in a debugger;
* ``--controller baseline`` / ``--swing semicircle`` / ``--config other.yaml``:
  what a changed controller would have commanded from the very same sensor
  data recorded on the robot (reported as the difference in joint targets,
  compensation angles and stability margin);
* with touch-down on, the tally of its hold check (``touchdown.hold_check_s``):
  how long the contacts of feet that took the load read open in each check
  window, against ``hold_open_s`` -- the numbers to set it by from a walk
  recorded with the robot's own foot sensors (its default is the simulator's).

This is open-loop replay: the recorded sensor data do not react to the new
commands. ``--sim`` is the closed loop: the recorded operator commands are
re-run through the controller on the simulated robot, and the report says how
far the simulated sensors are from the recorded ones (``replay_sim.py``).
"""
import math
from typing import Any, Dict, List, Optional

import numpy as np

from hexapod.firmware_py.service.logformat import input_command, input_sample


def replay(cfg, records: List[Dict[str, Any]], controller: Optional[str] = None,
           swing: Optional[str] = None, gait_kind: Optional[str] = None) -> Dict[str, Any]:
    """Feed recorded inputs to a fresh controller; compare with the recorded outputs."""
    from hexapod.firmware_py import controller as ctl
    usable = [r for r in records if "input" in r and "targets" in r]
    if not usable:
        raise ValueError("the log has no replayable ticks (no 'input'/'targets'; it was "
                         "written by an older version or without inputs)")
    s = ctl.init_controller(cfg, controller, swing, gait_kind)
    worst = 0.0
    worst_tick = -1
    first_diff = None
    state_diff = 0
    comp = []
    margins = []
    prev_cmd, prev_dict = None, None
    tally = _HoldTally(cfg, controller, swing, gait_kind)
    for k, rec in enumerate(usable):
        d = rec["input"]
        # the loop hands the controller the same Command object until the source
        # gives a new one (a mode request acts once per object): do the same
        if d["cmd"] is not None and d["cmd"] == prev_dict:
            cmd = prev_cmd
        else:
            cmd = input_command(d["cmd"])
        prev_cmd, prev_dict = cmd, d["cmd"]
        out = ctl.step(s, input_sample(d), cmd, d["dt"])
        tally.step(d, cmd)
        diff = float(np.abs(out.targets - np.asarray(rec["targets"], float)).max())
        if diff > worst:
            worst, worst_tick = diff, k
        if diff > 1e-12 and first_diff is None:
            first_diff = k
        if out.state != rec["state"]:
            state_diff += 1
        comp.append((out.comp_rx - rec["comp_rx"], out.comp_ry - rec["comp_ry"]))
        m_new, m_old = out.margin, rec["margin"]
        if m_old is not None and math.isfinite(m_new) and math.isfinite(m_old):
            margins.append((m_new, m_old))
    comp_a = np.abs(np.array(comp))
    m = np.array(margins) if margins else np.zeros((0, 2))
    return {
        "ticks": len(usable),
        "identical": worst == 0.0 and state_diff == 0,
        "max_target_diff_deg": round(math.degrees(worst), 6),
        "worst_tick": worst_tick,
        "first_differing_tick": first_diff,
        "ticks_in_another_state": state_diff,
        "max_compensation_diff_deg": round(math.degrees(float(comp_a.max())), 4)
        if comp_a.size else 0.0,
        "margin_min_mm": {"replayed": round(float(m[:, 0].min()) * 1e3, 2),
                          "recorded": round(float(m[:, 1].min()) * 1e3, 2)} if m.size else None,
        "hold_check": tally.report(),
    }


class _HoldTally:
    """The touch-down hold check's windows, from a second controller fed the same inputs
    whose check can never trip (``hold_open`` beyond ``hold_check``): a loss would
    freeze the replayed gait and end the windows there, and the tally would only ever
    show open times below ``hold_open``. For each foot whose window (``hold_check_s``
    into its stance) ended having counted (three or fewer feet down at some tick of
    it), the time its contact read open; and how many of them reach ``hold_open``
    (the feet the configured check finds lost)."""

    def __init__(self, cfg, controller, swing, gait_kind) -> None:
        from hexapod.firmware_py import controller as ctl
        self.tp = tp = cfg.touchdown
        self.on = tp.enabled and tp.hold_check > 0.0
        self.s = None
        if self.on:
            self.s = ctl.init_controller(cfg.with_touchdown(hold_open=tp.hold_check + 1.0),
                                         controller, swing, gait_kind)
        self.prev_t = np.full(6, np.inf)
        self.counted = np.zeros(6, bool)
        self.open: List[float] = []

    def step(self, d: Dict[str, Any], cmd) -> None:
        if not self.on:
            return
        from hexapod.firmware_py import controller as ctl, gait, touchdown
        s, tp = self.s, self.tp
        ctl.step(s, input_sample(d), cmd, d["dt"])
        td = s.td
        began = td.stance_t < self.prev_t                 # (a new stance: reset to 0)
        self.counted[began] = False
        win = td.stance_t < tp.hold_check
        if win.any():
            sup = touchdown.support_mask(tp, td, gait.swing_progress(s.gp, s.gs),
                                         s.gp.walking_legs)
            if int(sup.sum()) <= 3:
                self.counted |= win
        ended = (self.prev_t < tp.hold_check) & ~win & ~began & self.counted
        self.open.extend(float(v) for v in td.open_t[ended])
        self.prev_t = td.stance_t.copy()

    def report(self) -> Optional[Dict[str, Any]]:
        if not self.on:
            return None
        o = np.array(self.open)
        return {"windows": len(self.open), "hold_open_s": self.tp.hold_open,
                "hold_check_s": self.tp.hold_check,
                "would_be_lost": int((o >= self.tp.hold_open - 1e-9).sum()),
                "open_s_max": round(float(o.max()), 3) if o.size else None,
                "open_s_p99": round(float(np.percentile(o, 99)), 3) if o.size else None}


def register(sub) -> None:
    p = sub.add_parser("replay", help="replay a recorded run through the controller step")
    p.add_argument("log", help="telemetry log (JSON lines) from hexapod run or hexapod sim --log")
    p.add_argument("--controller", choices=("fuzzy", "baseline", "off"), default=None,
                   help="replay with another posture controller (default: as recorded)")
    p.add_argument("--swing", choices=("bezier", "semicircle"), default=None)
    p.add_argument("--json", action="store_true")
    p.add_argument("--sim", action="store_true",
                   help="closed loop: re-run the recorded commands on the simulated robot and "
                        "report the divergence of its sensors from the recorded ones")
    p.add_argument("--terrain", default=None,
                   help="with --sim: the scene (default: the log header's, else flat)")
    p.add_argument("--seed", type=int, default=0, help="with --sim: IMU noise seed (first run)")
    p.add_argument("--runs", type=int, default=3,
                   help="with --sim: replays with seeds SEED.. averaged into the servo "
                        "signals (default 3)")
    p.add_argument("--perturb", action="append", metavar="K=V",
                   help="with --sim: change the simulated robot (mass=, stiffness=, friction=)")
    p.add_argument("--png", default=None, help="with --sim: plot the divergence here")
    p.set_defaults(func=run)


def run(args) -> int:
    import json
    from hexapod.firmware_py.config import load_robot_config
    from hexapod.tools.cli import CommandError
    from hexapod.firmware_py.service.logformat import read_log
    try:
        header, records = read_log(args.log)
    except (OSError, ValueError) as exc:
        raise CommandError("cannot read %s: %s" % (args.log, exc)) from exc
    import os
    import sys
    path = args.config
    if path is None and header.get("config"):
        if os.path.exists(header["config"]):
            path = header["config"]
        else:
            print("hexapod replay: the recorded config %s is not here; using the default"
                  % header["config"], file=sys.stderr)
    cfg = load_robot_config(path)
    controller = args.controller or header.get("controller")
    swing = args.swing or header.get("swing")
    gait_kind = header.get("gait")
    if getattr(args, "sim", False):
        return _run_sim(args, cfg, dict(header, controller=controller, swing=swing), records)
    try:
        rep = replay(cfg, records, controller, swing, gait_kind)
    except ValueError as exc:
        raise CommandError("%s: %s" % (args.log, exc)) from exc
    rep.update(log=args.log, controller=controller, swing=swing, config=cfg.source)
    if args.json:
        print(json.dumps(rep, indent=2))
    else:
        print("%s: %d ticks replayed (%s, %s)" % (args.log, rep["ticks"], controller, swing))
        if rep["identical"]:
            print("  identical: every joint target and state matches the recording")
        else:
            print("  differs from tick %s: max joint target difference %.3f deg (tick %d), "
                  "%d ticks in another state, compensation differs by up to %.2f deg"
                  % (rep["first_differing_tick"], rep["max_target_diff_deg"], rep["worst_tick"],
                     rep["ticks_in_another_state"], rep["max_compensation_diff_deg"]))
        if rep["margin_min_mm"]:
            print("  minimum stability margin: recorded %.1f mm, replayed %.1f mm"
                  % (rep["margin_min_mm"]["recorded"], rep["margin_min_mm"]["replayed"]))
        hc = rep["hold_check"]
        if hc and hc["windows"]:
            print("  touch-down hold check: %d stance windows, contact open at most %.2f s "
                  "(p99 %.2f) of the %.2f s allowed in %.2f s; %d would stop the walk"
                  % (hc["windows"], hc["open_s_max"], hc["open_s_p99"], hc["hold_open_s"],
                     hc["hold_check_s"], hc["would_be_lost"]))
    return 0


def _run_sim(args, cfg, header, records) -> int:
    import json
    from hexapod.tools.cli import CommandError, require_sim
    require_sim("hexapod replay --sim")
    from hexapod.tools import replay_sim
    from hexapod.tools.hil import parse_perturb
    usable = [r for r in records if "input" in r]
    if not usable:
        raise CommandError("%s: no ticks with recorded inputs" % args.log)
    try:
        runs = replay_sim.simulate_seeds(cfg, header, usable, terrain=args.terrain,
                                         seed=args.seed, runs=max(1, args.runs),
                                         perturb=parse_perturb(args.perturb))
    except ValueError as exc:
        raise CommandError(str(exc)) from None
    rep = replay_sim.divergence(cfg, usable, runs[0], more=runs[1:])
    if args.png:
        replay_sim.plot(rep, args.png, title="%s vs simulator" % args.log)
    out = replay_sim.report_json(rep)
    out.update(log=args.log, terrain=args.terrain or header.get("terrain") or "flat",
               png=args.png)
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        replay_sim.print_report(rep, args.log)
        if args.png:
            print("  plot: %s" % args.png)
    return 0
