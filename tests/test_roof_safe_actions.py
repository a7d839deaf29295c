"""Closed loop in MuJoCo, issue 11: the safe actions hold the roof.

Standing still, a CROUCH and a SIT on a steep roof keep every foot where it is
(ground truth: ``sim.truth.foot_positions``) and never move the body toward the
eave; the steepest rated roof (7/12) is stood up on, 8/12 refused. Before issue 11 a 7/12 roof slid the
standing robot 51 mm in 20 s (posture-loop joint dither) and a SIT on it slid
the body 107 mm (docs/method.md, "Safe actions on a roof").
"""
import math

import numpy as np
import pytest

pytest.importorskip("mujoco")
from hexapod.sim_hal import SimHal  # noqa: E402

from hexapod.firmware_py.commands import Command  # noqa: E402
from hexapod.firmware_py.service import loop  # noqa: E402


def _uphill(terrain):
    rise = float(terrain.split("-")[1].split("/")[0])
    th = math.atan2(rise, 12.0)
    return np.array([0.0, math.cos(th), math.sin(th)])    # the roofs rise along +y


def _run(cfg, terrain, seconds, action=None, at=1.5, initial="standing"):
    """Stand on ``terrain``; ``at`` s after ready force ``action`` (crouch | sit); return
    the records from then on and the true feet / body when it was forced and at the end."""
    sim = SimHal(cfg, terrain=terrain, seed=0, realism=True, initial=initial)
    out = {"recs": [], "all": [], "t0": None}

    def on_tick(rec, state):
        if out["t0"] is None and rec.state == "ready":
            out["t0"] = rec.t
        if out["t0"] is None:
            return
        out["all"].append(rec)
        if rec.t - out["t0"] < at:
            return
        if "feet0" not in out:
            out["feet0"] = sim.truth.foot_positions().copy()
            out["body0"] = sim.truth.body_position().copy()
            if action == "crouch":
                # what a tilt_high fault does (CROUCH), held for the whole run
                state.sup.latch("tilt_high", "forced by the test")
        out["recs"].append(rec)

    def source(t):
        return Command(mode="sit") if action == "sit" and t >= at else Command()
    stats = loop.run(sim.hal, cfg, source, seconds, on_tick=on_tick)
    up = _uphill(terrain)
    out["stats"] = stats
    out["feet_moved"] = np.linalg.norm(sim.truth.foot_positions() - out["feet0"], axis=1)
    out["downhill"] = -float((sim.truth.body_position() - out["body0"]) @ up)
    out["fallen"] = sim.truth.fallen()
    return out


@pytest.mark.slow
def test_stands_20_s_on_a_7_12_roof_without_sliding_or_sitting(robot):
    """From 1.5 s after ready: the posture compensation's tilt-in (~11 deg in ~0.9 s)
    itself lets the feet slip ~13 mm on 7/12 (docs/method.md); then the stance is quiet:
    constant servo targets, and (with the simulator's noslip contact) no creep."""
    res = _run(robot, "pitch-7/12", 21.5, at=1.5)
    states = {r.state for r in res["all"]}
    assert states == {"ready"}, states
    faults = set().union(*(r.faults for r in res["all"]))
    assert not faults, faults                     # before: tilt_high (30.3 deg > 30)
    assert not res["fallen"]
    assert res["downhill"] < 0.003, res["downhill"]          # before: 51 mm
    assert res["feet_moved"].max() < 0.003, res["feet_moved"]


@pytest.mark.slow
@pytest.mark.parametrize("action", ["crouch", "sit"])
def test_a_forced_safe_action_on_a_7_12_roof_leaves_the_feet_where_they_were(robot, action):
    res = _run(robot, "pitch-7/12", 4.5, action=action)
    recs = res["recs"]
    assert recs[-1].action == ("crouch" if action == "crouch" else "none")
    assert recs[-1].state == ("ready" if action == "crouch" else "sitting")
    assert all(r.torque for r in recs)            # sitting on a steep roof: torque kept
    assert not res["fallen"]
    assert res["feet_moved"].max() < 0.005, res["feet_moved"]
    assert res["downhill"] < 0.005, res["downhill"]


@pytest.mark.slow
def test_stands_up_on_the_steepest_rated_roof_and_not_beyond(robot):
    """Issue 11: the stand-up was refused on 7/12 (world tilt > tilt_crouch_deg); the roof
    pitch is checked against the rating instead (rated_pitch_deg 32: 7/12 = 30.3 deg
    stands up, 8/12 = 33.7 deg is refused -- walking there fell in the envelope)."""
    for roof, rated in (("pitch-7/12", True), ("pitch-8/12", False)):
        sim = SimHal(robot, terrain=roof, seed=0, realism=True, initial="sitting")
        seen: list = []
        st = loop.run(sim.hal, robot, lambda t: Command(), 1.0,
                      on_tick=lambda r, s, seen=seen: seen.append(r.state))
        assert (st.t_ready is not None and "ready" in seen) == rated, (roof, st.faults, seen[-1])
        assert not sim.truth.fallen(allow_body_contact=not rated)   # (refused: still sitting)


@pytest.mark.slow
@pytest.mark.parametrize("command,fault", [
    (dict(yaw_rate=math.radians(20)), "slope_turn"),
    (dict(vx=0.1), "slope_across"),
    (dict(vx=0.07, vy=0.07), "slope_across"),          # diagonally up: refused as well
])
def test_a_turn_or_a_walk_across_a_roof_beyond_their_rating_is_refused(robot, command, fault):
    """Issue 11: turning in place and walking along the contour slide the robot down a
    roof steeper than their ratings (a full turn on 6/12 slid it 0.5 m, docs/results.md
    "Envelope"): on 4/12 the command is refused -- the fault says why, the robot stands
    where it is, facing where it faced (from 1.5 s after ready: the posture compensation
    first tilts the body ~20 mm over its feet)."""
    sim = SimHal(robot, terrain="pitch-4/12", seed=0, realism=True, initial="standing")
    seen = {"faults": set(), "states": set(), "t0": None}

    def on_tick(rec, state):
        if seen["t0"] is None and rec.state == "ready":
            seen["t0"] = rec.t
        if seen["t0"] is not None and "body0" not in seen and rec.t - seen["t0"] >= 1.5:
            seen["body0"] = sim.truth.body_position().copy()
            seen["yaw0"] = sim.truth.body_angles()[2]
        if seen["t0"] is not None:
            seen["faults"].update(rec.faults)
            seen["states"].add(rec.state)

    def source(t):
        return Command(t=t, **command) if seen["t0"] is not None else Command(t=t)
    loop.run(sim.hal, robot, source, 7.0, on_tick=on_tick)
    assert fault in seen["faults"] and seen["states"] == {"ready"}, seen
    moved = sim.truth.body_position() - seen["body0"]
    assert float(np.linalg.norm(moved)) < 0.005, moved
    turned = (sim.truth.body_angles()[2] - seen["yaw0"] + math.pi) % (2 * math.pi) - math.pi
    assert abs(math.degrees(turned)) < 1.0, math.degrees(turned)


@pytest.mark.slow
@pytest.mark.parametrize("action", ["walk_hold", "walk_sit"])
def test_a_stop_from_a_walk_up_a_7_12_roof_does_not_slide_it_back(robot, action):
    """Walking up 7/12 at 0.05 m/s, a HOLD (forced ``margin``) or the operator's sit: the
    swinging feet land and no foot lifts again (``gait.stop_in_place_pitch_deg``). With
    the steps home it slid 15-21 mm back down the roof (seeds 0-2), now <= 5.3 mm."""
    from hexapod.tools import roof_safety
    res = roof_safety.run_action(robot, "pitch-7/12", action, seed=0, t_after=3.0)
    assert res["stood_up"] and not res["fell"]
    assert res["states"][-1] == ("ready" if action == "walk_hold" else "sitting")
    assert res["body_downhill_max_mm"] < 5.0, res
