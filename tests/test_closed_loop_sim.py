"""Closed loop in MuJoCo: the controller walks 1 m on flat and 1 m up a 4/12 roof
without falling, with a positive stability margin at every tick.

The margin is checked twice: the controller's own estimate (IMU attitude,
commanded feet) and a ground-truth one (true foot positions of the feet the gait
has in stance, true CoG, projected along world gravity).
"""
import math

import numpy as np
import pytest

pytest.importorskip("mujoco")
try:
    from hexapod.sim_hal import SimHal
except ImportError as exc:           # pragma: no cover - until the sim HAL lands
    pytest.skip("hexapod.sim_hal not importable yet: %s" % exc, allow_module_level=True)

from hexapod.firmware_py import stability
from hexapod.firmware_py.service import loop
from hexapod.firmware_py.commands import Command


def walk(cfg, terrain, seconds, speed=0.1, stop_after=None, **kw):
    sim = SimHal(cfg, terrain=terrain, seed=0, realism=True, initial="standing")
    out = {"est": [], "true": [], "fallen": False, "pos": [], "states": [], "faults": set()}

    def on_tick(rec, state):
        out["states"].append(rec.state)
        out["faults"].update(rec.faults)
        if rec.state in ("walking", "ready"):
            out["est"].append(rec.margin)
            out["true"].append(stability.stability_margin(
                sim.truth.foot_positions(), rec.stance, np.eye(3), sim.truth.cog()))
            out["pos"].append(sim.truth.body_position().copy())
            if len(out["pos"]) % 10 == 0 and sim.truth.fallen():
                out["fallen"] = True

    def source(t):
        if stop_after is not None and t > stop_after:
            return Command()
        return Command(vy=speed)
    stats = loop.run(sim.hal, cfg, source, seconds, on_tick=on_tick, **kw)
    out["fallen"] = out["fallen"] or sim.truth.fallen()
    out["stats"] = stats
    out["sim"] = sim
    p = np.array(out["pos"])
    d = p[-1] - p[0]
    out["distance"] = float(np.hypot(d[1], d[2]))     # along the roof (it rises along +y)
    out["lateral"] = float(d[0])
    return out


def _check(res, min_distance=1.0):
    assert not res["fallen"]
    assert res["stats"].t_ready is not None
    assert res["distance"] >= min_distance, res["distance"]
    assert abs(res["lateral"]) < 0.15 * res["distance"]
    assert min(res["est"]) > 0.0
    assert min(res["true"]) > 0.0
    assert res["stats"].overruns == 0
    assert not (res["faults"] - {"command_timeout"}), res["faults"]


@pytest.mark.slow
def test_walks_1m_on_flat(robot):
    res = walk(robot, "flat", 12.0)
    _check(res)


@pytest.mark.slow
def test_walks_1m_up_a_4_12_roof(robot):
    res = walk(robot, "pitch-4/12", 14.0)
    _check(res)
    assert res["pos"][-1][2] - res["pos"][0][2] > 0.3      # it really climbed


@pytest.mark.slow
def test_baseline_semicircle_walks_up_a_4_12_roof(robot):
    res = walk(robot, "pitch-4/12", 14.0, controller="baseline", swing="semicircle")
    _check(res)


@pytest.mark.slow
def test_stops_on_the_neutral_footholds(robot):
    res = walk(robot, "flat", 5.0, stop_after=2.0)
    assert not res["fallen"]
    assert res["states"][-1] == "ready"
    s = res["sim"]
    assert min(res["true"]) > 0.0
    # standing: the gait reports six feet down on their neutral footholds, and the
    # true feet are all at ground level (flat floor: same height within a few mm;
    # the touch sensors flicker on lightly loaded feet, so heights are used)
    st = res["stats"]
    assert st.final_state == "ready"
    z = s.truth.foot_positions()[:, 2]
    assert z.max() - z.min() < 0.004, z


@pytest.mark.slow
def test_taller_stance_lets_posture_control_work_while_walking(robot):
    """At the vendor pose the femur headroom goes to the swing; 115 mm frees some for tilt."""
    from hexapod.firmware_py.config import load_yaml_dict, parse_robot_config
    d = load_yaml_dict()
    d["gait"]["stance_height_mm"] = 115
    cfg = parse_robot_config(d)
    pitch = {}
    for ctrl in ("fuzzy", "off"):
        sim = SimHal(cfg, terrain="pitch-4/12", seed=0, realism=True, initial="standing")
        seen = []

        def on_tick(rec, state, sim=sim, seen=seen):
            if rec.state == "walking":
                seen.append(sim.truth.body_angles()[0])
        loop.run(sim.hal, cfg, lambda t: Command(vy=0.1), 10.0, on_tick=on_tick,
                 controller=ctrl)
        assert not sim.truth.fallen()
        pitch[ctrl] = float(np.mean(seen[300:]))
    slope = math.atan(4.0 / 12.0)
    assert abs(pitch["off"] - slope) < math.radians(1.5)       # body follows the roof
    assert pitch["fuzzy"] < pitch["off"] - math.radians(2.0)   # compensation levels it


@pytest.mark.slow
@pytest.mark.parametrize("terrain", ["flat", "pitch-4/12"])
def test_stand_up_from_sitting_walk_and_sit_down(robot, terrain):
    """On flat ground the sit ends in the sitting pose, torque off. On a roof (issue 11)
    it sits in place: the sitting pose pushes the feet out and drops the body (61 mm
    downhill on 4/12) and torque off lets it slide, so the feet stay and the torque
    stays on (loop.sit_torque_off_max_pitch_deg)."""
    sim = SimHal(robot, terrain=terrain, seed=0, realism=True, initial="sitting")
    q0 = sim.hal.servos.read_joint_positions()
    states, _targets = [], []
    feet_at_sit = []
    writes = []
    real_write = sim.hal.servos.write_joint_targets

    def spy(q, move_time):
        writes.append(np.array(q, float))
        return real_write(q, move_time)
    sim.hal.servos.write_joint_targets = spy

    def source(t):
        return Command(vy=0.1) if t < 3.0 else Command(mode="sit")

    def on_tick(r, s):
        states.append(r.state)
        if r.state == "sitting" and not r.gait_active:
            feet_at_sit.append(r.t)
            if len(feet_at_sit) == 30:      # the steps finished, the last foot down 0.3 s
                feet_at_sit.append(sim.truth.foot_positions().copy())
    st = loop.run(sim.hal, robot, source, 15.0 if terrain == "flat" else 8.0, on_tick=on_tick)
    order = [x for i, x in enumerate(states) if i == 0 or states[i - 1] != x]
    assert not sim.truth.fallen() and not st.faults
    if terrain != "flat":
        assert order == ["calibrating", "standing_up", "ready", "walking", "sitting"]
        assert st.final_state == "sitting"
        moved = np.linalg.norm(sim.truth.foot_positions() - feet_at_sit[30], axis=1)
        assert moved.max() < 0.005, moved
        return
    assert order == ["calibrating", "standing_up", "ready", "walking", "sitting", "disarmed"]
    q = np.array(writes)
    # the stand-up ramp starts from the read-back joints (bus resolution 1 deg) ...
    assert np.abs(q[0] - q0).max() <= math.radians(1.0) + 1e-9
    # ... and no commanded joint ever jumps (swing included): never faster than the
    # servo's no-load speed (cfg.servos.no_load_speed, 400 deg/s = 4 deg per tick)
    assert np.abs(np.diff(q, axis=0)).max() < robot.servos.no_load_speed * robot.dt
    assert sim.truth.height_above_surface() < 0.05


@pytest.mark.slow
def test_five_leg_gait_after_a_leg_is_marked_failed(robot):
    sim = SimHal(robot, terrain="flat", seed=0, realism=True, initial="standing")
    fail = Command(mode="fail_leg", leg=1)
    recs, true_margin, pos = [], [], []

    def source(t):
        return fail if 2.0 < t < 2.05 else Command(vy=0.06)

    def on_tick(rec, state):
        recs.append(rec)
        if rec.state in ("walking", "ready", "five_leg_transition"):
            true_margin.append(stability.stability_margin(
                sim.truth.foot_positions(), rec.stance, np.eye(3), sim.truth.cog()))
            pos.append(sim.truth.body_position().copy())
    st = loop.run(sim.hal, robot, source, 16.0, on_tick=on_tick)
    states = [r.state for r in recs]
    assert "five_leg_transition" in states and st.final_state == "walking"
    assert not sim.truth.fallen() and not st.faults
    assert min(true_margin) > 0.0
    after = [r for r in recs if r.failed_leg == 1 and r.state == "walking"]
    assert len(after) > 500 and not any(r.stance[1] for r in after)
    assert sim.truth.foot_positions()[1, 2] > 0.03        # the failed foot is up, parked
    d = np.array(pos[-1]) - np.array(pos[0])
    # the five-leg gait stretches its cycle (gait.min_swing_time_s): ~0.05 m/s at most
    assert d[1] > 0.5


@pytest.mark.slow
def test_heading_hold_keeps_the_robot_straight_on_rough_roof(robot):
    """A steady yaw disturbance (a gust, or bumps on a rough roof) turns an unheld
    robot; the heading hold turns it back. On a roof a slow turn walks it off the side."""
    from hexapod.firmware_py.config import load_yaml_dict, parse_robot_config
    worst = {}
    for gain in (1.0, 0.0):
        d = load_yaml_dict()
        d["gait"]["heading_hold_gain"] = gain
        cfg = parse_robot_config(d)
        sim = SimHal(cfg, terrain="rough", seed=0, realism=True, initial="standing")
        yaw = []

        def on_tick(r, s, sim=sim, yaw=yaw):
            yaw.append(sim.truth.body_angles()[2])
            if r.state == "walking" and len(yaw) == 400:
                sim.push((0.0, 0.0, 0.0), (0.0, 0.0, 0.8))     # 0.8 N m about +z
        loop.run(sim.hal, cfg, lambda t: Command(vy=0.1), 14.0, on_tick=on_tick)
        assert not sim.truth.fallen()
        worst[gain] = float(np.abs(yaw[len(yaw) // 2:]).mean())
    assert worst[0.0] > math.radians(12.0)        # the disturbance turns an unheld robot
    assert worst[1.0] < math.radians(6.0)         # the hold keeps turning it back


@pytest.mark.slow
def test_shift_overflow_keeps_more_margin_than_clip_on_a_6_12_roof(robot):
    from hexapod.firmware_py.config import load_yaml_dict, parse_robot_config
    low = {}
    for mode in ("shift", "clip"):
        d = load_yaml_dict()
        d["loop"]["compensation_overflow"] = mode
        res = walk(parse_robot_config(d), "pitch-6/12", 8.0)
        assert not res["fallen"] and min(res["true"]) > 0.0
        low[mode] = min(res["true"])
    assert low["shift"] > low["clip"] + 0.005


def _eave_stop(cfg, seed=0):
    """Walk backward down a 2/12 roof toward the eave (a 1 m drop) with foot contact
    sensing and check the stop: fault ``foothold`` and no tilt fault, nothing fallen,
    torque on, the body above the roof with most feet on it, the gait frozen, and the
    probing foot never commanded where its leg cannot go."""
    from hexapod.firmware_py import kinematics
    from hexapod.sim_hal import make_terrain
    sim = SimHal(cfg, terrain=make_terrain("pitch-2/12"), seed=seed, realism=True,
                 initial="standing")
    recs, steps = [], []
    hc = loop.HalController(sim.hal, cfg, lambda t: Command(vy=-0.1))
    prev = [None]

    def tick(now, dt):
        recs.append(hc.tick(now, dt))
        feet = kinematics.legs_fk(cfg, hc.last_targets)
        if prev[0] is not None and recs[-1].state == "walking":
            steps.append(np.abs(feet - prev[0]).max())
        prev[0] = feet
        return not sim.truth.fallen()
    loop.RateLoop(sim.hal.clock, cfg.dt).run(tick, max_ticks=int(14.0 / cfg.dt))
    faults = set().union(*(r.faults for r in recs))
    assert "foothold" in faults and not {"tilt", "tilt_high"} & faults, faults
    assert not sim.truth.fallen() and recs[-1].torque
    feet = sim.truth.foot_positions()
    assert sim.truth.body_position()[1] > 0.0                # the body is above the roof
    assert (feet[:, 1] > 0.0).sum() >= 4                     # most feet still on it
    assert np.abs(sim.truth.body_angles()[:2]).max() < cfg.supervisor.tilt_crouch  # rad
    assert len({r.phase for r in recs[-100:]}) == 1      # frozen, not stepping on
    # the probing foot never went where its leg cannot (review: IK-clamped targets
    # jumped 5-15 mm per tick there); a plain walk moves a foot <= ~3 mm per tick
    assert max(steps) < 0.005, max(steps)
    return hc


def test_with_foot_contact_sensing_the_robot_stops_at_the_eave(robot):
    """With touch-down detection (touchdown.enabled, the simulated foot switches) the
    first foot that finds no roof stops the walk -- fault foothold, gait frozen, the body
    leaning away from the edge -- and the robot stays on the roof, torque on. (Without
    contact sensing it tips over, faults on tilt and sits down hanging over the edge.)

    On the simulator before issue #15 (the ``legacy`` preset). With the new defaults
    (servo lost motion, softer contact, longer bus latency) the stop is still
    ``foothold`` but seed 0 also trips ``tilt_high`` and ``ik`` on the way: the eave
    result is model-dependent (docs/results.md)."""
    from hexapod.sim_hal import apply_preset
    _eave_stop(apply_preset(robot, "legacy").with_touchdown(enabled=True))


def test_with_the_ground_model_the_robot_stops_at_the_eave(robot):
    """The eave stop with the ground model on (issue 10), on the simulator's defaults:
    the model predicts the roof plane going on; the first foot that finds nothing there
    is a surprise, searched for and ``missing``: the same stop."""
    _eave_stop(robot.with_touchdown(enabled=True).with_ground_model(enabled=True))


def test_with_the_ground_model_a_foot_on_the_edge_line_does_not_tip_it_over(robot):
    """Seed 2 of the eave walk (it tipped over the edge before the hold check): a rear
    foot lands with its sphere on the roof's very edge line, the contact closes, then
    reads open as the foot takes the load. The hold check (``touchdown.hold_check_s``)
    finds it lost and the walk stops: the same clean stop as a foot that finds nothing.
    (Here the freeze and the lost flag do it; the feet in the air going down is tested
    in tests/test_touchdown.py.)"""
    hc = _eave_stop(robot.with_touchdown(enabled=True).with_ground_model(enabled=True),
                    seed=2)
    assert hc.state.td.lost.any()


@pytest.mark.xfail(strict=True, reason="known bug, not fixed: a rear foot finds the eave's "
                   "edge line by its search and holds the load there for 0.2 s (past the hold "
                   "check), then slides off with the other tripod in the air; the robot tips "
                   "over the eave (seed 6 of 0-19 with the ground model); docs/results.md "
                   "'The eave with the ground model'")
def test_with_the_ground_model_a_foot_that_holds_on_the_edge_line_does_not_tip_it_over(robot):
    """Seed 6 of the eave walk: the case still to fix. Strict: once it passes, this
    marker goes and the test stays."""
    _eave_stop(robot.with_touchdown(enabled=True).with_ground_model(enabled=True), seed=6)


def _model_walk(robot, terrain, seed=0):
    from hexapod.tools import sim_runs
    cfg = robot.with_touchdown(enabled=True).with_ground_model(enabled=True)
    made = []

    def source(sim):
        from hexapod.firmware_py.ground_model import GroundFootholds
        made.append(GroundFootholds(cfg.ground_model))
        return made[-1]
    r = sim_runs.run_walk(cfg, terrain=terrain, duration=20.0, vy=0.1, seed=seed,
                          footholds=source)
    return r, made[-1]


def test_with_the_ground_model_the_robot_crosses_the_ridge(robot):
    """Issue 10: the 30 deg ridge (+15 / -15), foot contacts and the ground model: the
    crossing ends at the goal line with no fault, and the model has learnt the second
    roof face (a facet sloping down, found by the front feet)."""
    r, src = _model_walk(robot, "ridge")
    assert r["outcome"] == "ok" and r["reached_goal"] and not r["faults"], r["faults"]
    slopes = [math.degrees(math.atan(f.coef[2])) for f in src.model.facets]
    assert any(s < -10.0 for s in slopes), slopes


def test_with_the_ground_model_the_valley_ends_in_a_clean_stop(robot):
    """Issue 10, what is not solved yet: in the 135 deg valley the legs' range (about
    -40..+30 mm about the stance plane) cannot span the crease under the middle legs
    (~72 mm). The walk must then end as a latched stop -- a foot that finds no ground
    (``foothold``) or a tripod left with two feet down (``margin``) -- nothing fallen,
    never stepping on (docs/results.md)."""
    r, _ = _model_walk(robot, "valley")
    assert r["outcome"] in ("ok", "faulted"), r["outcome"]
    assert not r["fell"]
    if r["outcome"] == "faulted":
        assert {"foothold", "margin"} & set(r["faults"]), r["faults"]


def test_the_hold_check_does_not_stop_a_wave_gait_on_fsr_feet(robot):
    """Found while measuring the hold check: in a wave gait five feet share the weight
    and the simulated FSR of a foot that holds reads open most of its first 0.2 s; the
    check counted that (a foot was in the air) and stopped a walk up 4/12 on a foot it
    called lost (6.4 s in, seed 1). It counts only with three or fewer feet down now."""
    from hexapod.sim_hal import make_terrain
    cfg = robot.with_touchdown(enabled=True).with_ground_model(enabled=True) \
        .with_foot_sensors(kind="fsr")
    sim = SimHal(cfg, terrain=make_terrain("pitch-4/12"), seed=1, realism=True,
                 initial="standing", feet="fsr")
    hc = loop.HalController(sim.hal, cfg, lambda t: Command(vy=0.05), gait_kind="wave")
    loop.RateLoop(sim.hal.clock, cfg.dt).run(lambda now, dt: (hc.tick(now, dt), True)[1],
                                             max_ticks=int(9.0 / cfg.dt))
    assert hc.state.mode == "walking" and not hc.state.sup.latched, hc.state.sup.latched
    assert sim.truth.body_position()[1] > 0.1                 # it walked up the roof
