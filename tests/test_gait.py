"""Gait: feet-down guarantees, exact stance endpoints, peak height, velocity continuity,
ramps, stop on the neutral footholds, wave / ripple / five-leg."""
import dataclasses

import numpy as np
import pytest

from hexapod.firmware_py import bezier, config, gait, kinematics, stability

DT = 0.01


def run(gp, cmd, ticks, stop_after=None, dt=DT, in_place=False):
    """Step the gait; returns per-tick feet (T, 6, 3), stance (T, 6), swing flags, twists."""
    gs = gait.init_gait(gp)
    feet, stance, p0, tw = [], [], [], []
    for k in range(ticks):
        c = cmd if stop_after is None or k < stop_after else (0.0, 0.0, 0.0)
        f, st = gait.step(gp, gs, *c, dt, in_place=in_place)
        feet.append(f.copy())
        stance.append(st.copy())
        p0.append(gs.p0.copy())
        tw.append((gs.vx, gs.vy, gs.wz, gs.active))
    return np.array(feet), np.array(stance), np.array(p0), np.array(tw), gs


@pytest.fixture(scope="module")
def tripod(robot):
    return gait.GaitParams.from_config(robot.with_arm(swing="bezier"), kind="tripod")


def test_tripod_sets_match_the_paper(tripod):
    off = tripod.offsets
    assert {i for i in range(6) if off[i] == 0.0} == {0, 4, 2}     # A = R1, L2, R3
    assert {i for i in range(6) if off[i] == 0.5} == {5, 1, 3}     # B


@pytest.mark.parametrize("cmd", [(0.0, 0.1, 0.0), (0.1, 0.0, 0.0), (0.0, 0.0, 0.4),
                                 (0.04, -0.06, -0.3)])
def test_tripod_three_feet_down_always_and_swing_sets_alternate(tripod, cmd):
    feet, stance, _, tw, gs = run(tripod, cmd, 700, stop_after=450)
    assert stance.sum(axis=1).min() >= 3
    swing = ~stance
    a, b = np.zeros(6, bool), np.zeros(6, bool)
    a[[0, 4, 2]] = True
    b[[5, 1, 3]] = True
    for row in swing:
        assert not (row & a).any() or not (row & b).any()   # never legs of both sets
    assert swing[:, [0, 4, 2]].any() and swing[:, [5, 1, 3]].any()
    # first step of Fig. 4: set A lifts first
    first = np.argmax(swing.any(axis=1))
    assert set(np.flatnonzero(swing[first])) == {0, 2, 4}
    assert not gs.active and stance[-1].all()


def test_swing_starts_and_ends_exactly_at_the_stance_endpoints(tripod):
    v = 0.1
    feet, stance, p0, tw, _ = run(tripod, (0.0, v, 0.0), 600)
    steady = np.flatnonzero(np.abs(tw[:, 1] - v) < 1e-12)[0] + 100    # ramp done, one cycle on
    td = tripod.neutral.copy()
    td[:, 1] += 0.5 * v * tripod.t_stance
    lo = tripod.neutral.copy()
    lo[:, 1] -= 0.5 * v * tripod.t_stance
    n_td = n_lo = 0
    for k in range(steady, len(feet)):
        for i in range(6):
            if not stance[k - 1, i] and stance[k, i]:          # touch-down
                assert np.allclose(feet[k, i], td[i], atol=1e-9)
                n_td += 1
            if stance[k - 1, i] and not stance[k, i]:          # lift-off
                # the swing starts where the stance ended: the stance endpoint n - s/2
                assert np.allclose(p0[k, i], lo[i], atol=1e-9)
                assert np.allclose(feet[k - 1, i, :2] + [0.0, -v * DT], p0[k, i, :2], atol=1e-9)
                n_lo += 1
    assert n_td >= 6 and n_lo >= 6


def test_stance_is_linear_at_body_speed(tripod):
    v = 0.08
    feet, stance, _, tw, _ = run(tripod, (0.0, v, 0.0), 500)
    k0 = np.flatnonzero(np.abs(tw[:, 1] - v) < 1e-12)[0]
    for k in range(k0 + 1, len(feet)):
        both = stance[k] & stance[k - 1]
        if not both.any():
            continue          # tripod: one set lands as the other lifts
        d = feet[k, both] - feet[k - 1, both]
        # eq. 19: straight back at body speed (touch-down ticks excluded: partial step)
        full = np.abs(d[:, 1] + v * DT) < 1e-9
        assert full.sum() >= max(1, both.sum() - 3)
        assert np.allclose(d[full, 0], 0.0, atol=1e-12) and np.allclose(d[full, 2], 0.0)


@pytest.mark.parametrize("swing", ["bezier", "semicircle"])
def test_swing_peak_is_h(robot, swing):
    gp = gait.GaitParams.from_config(robot.with_arm(swing=swing), kind="tripod")
    feet, stance, _, _, _ = run(gp, (0.0, 0.1, 0.0), 400)
    lift = feet[:, :, 2] - gp.neutral[None, :, 2]
    assert lift.max() == pytest.approx(gp.height, abs=1e-6)
    assert np.all(lift[stance] == 0.0)


def _transition_velocity_jump(gp, v=0.1, dt=0.0005):
    # fine ticks so that the finite-difference residual (acceleration * dt) is small
    n = int(round(4.0 / dt))
    feet, stance, _, tw, _ = run(gp, (0.0, v, 0.0), n, dt=dt)
    k0 = np.flatnonzero(np.abs(tw[:, 1] - v) < 1e-12)[0] + int(round(0.8 / dt))
    jumps = []
    for k in range(k0, len(feet) - 1):
        for i in range(6):
            if stance[k - 1, i] and not stance[k, i]:
                v_before = (feet[k - 1, i, :2] - feet[k - 2, i, :2]) / dt
                v_after = (feet[k + 1, i, :2] - feet[k, i, :2]) / dt
                jumps.append(np.abs(v_after - v_before).max())
    assert jumps
    return max(jumps)


def test_bezier_velocity_is_continuous_at_the_transition(robot):
    v = 0.1
    matched = gait.GaitParams.from_config(robot.with_arm(swing="bezier"), kind="tripod")
    assert matched.control == "matched"
    semi = gait.GaitParams.from_config(robot.with_arm(swing="semicircle"), kind="tripod")
    paper = dataclasses.replace(matched, config=dataclasses.replace(matched.config,
                                                                   bezier_control="paper"))
    j_bez = _transition_velocity_jump(matched, v)
    # a finite difference over one tick: the residual is O(acceleration * dt)
    assert j_bez < 0.05 * v
    assert _transition_velocity_jump(semi, v) > 0.5 * v
    assert _transition_velocity_jump(paper, v) > 0.5 * v


def test_velocity_ramps_and_limits(tripod):
    feet, stance, _, tw, _ = run(tripod, (0.0, 5.0, 0.0), 300)
    dv = np.diff(tw[:, 1])
    assert dv.max() <= tripod.accel * DT + 1e-12
    assert tw[:, 1].max() <= tripod.max_speed + 1e-12
    vx, vy, wz = gait.limit_twist(tripod, 0.0, 0.12, 0.5)
    s = np.hypot(vx - wz * tripod.neutral[:, 1], vy + wz * tripod.neutral[:, 0]) * tripod.t_stance
    assert s.max() <= tripod.max_stride + 1e-12
    with pytest.raises(ValueError, match="finite"):
        gait.limit_twist(tripod, float("nan"), 0.0, 0.0)


def test_stop_returns_feet_to_neutral_before_standing(tripod):
    feet, stance, _, tw, gs = run(tripod, (0.0, 0.1, 0.2), 900, stop_after=400)
    active = tw[:, 3].astype(bool)
    k_stop = np.flatnonzero(active)[-1] + 1
    assert k_stop < len(feet)                       # it did stop
    # while reporting "not active" the feet are home and down
    for k in range(k_stop, len(feet)):
        assert stance[k].all()
        assert np.abs(feet[k, :, :2] - tripod.neutral[:, :2]).max() < tripod.stop_tolerance
    # and just before, some foot was not yet home or in the air (it did work to get there)
    assert not stance[k_stop - 41:k_stop].all() or \
        np.abs(feet[k_stop - 41, :, :2] - tripod.neutral[:, :2]).max() > tripod.stop_tolerance


@pytest.mark.parametrize("kind", ["tripod", "ripple", "wave"])
def test_a_stop_in_place_lifts_no_foot_and_ends_when_the_swinging_feet_land(robot, kind):
    """``in_place`` (a steep roof): once the command is zero no leg lifts again; the
    swings under way end, and then the gait stops on six feet where they are."""
    gp = gait.GaitParams.from_config(robot, kind=kind)
    stop = 437                                  # mid-swing of some leg, at full speed
    feet, stance, _, tw, gs = run(gp, (0.0, 0.08, 0.0), 700, stop_after=stop, in_place=True)
    swing = ~stance
    assert swing[stop - 1].any()
    lifts = swing[1:] & ~swing[:-1]             # a foot leaves the ground
    assert not lifts[stop - 1:].any()
    landed = stop + np.flatnonzero(~swing[stop:].any(axis=1))[0]   # all six down
    assert landed - stop <= gp.t_swing / DT + 1
    active = tw[:, 3].astype(bool)
    assert not active[landed:].any() and active[landed - 1]
    assert (tw[landed:, :3] == 0.0).all()
    assert np.abs(np.diff(feet[landed:], axis=0)).max() == 0.0          # and stays there
    # not on the neutral footholds: the stop did not take the steps home
    assert np.abs(feet[-1, :, :2] - gp.neutral[:, :2]).max() > gp.stop_tolerance
    step = np.abs(np.diff(feet, axis=0)).max(axis=(1, 2))
    assert step[stop - 1:].max() <= step[:stop - 1].max() + 1e-12      # no jump at the stop


def test_feet_never_jump(tripod):
    feet, _, _, _, _ = run(tripod, (0.03, 0.1, 0.3), 800, stop_after=500)
    step = np.abs(np.diff(feet, axis=0)).max()
    assert step < 0.004          # m per 10 ms tick (swing peak speed ~0.3 m/s)


@pytest.mark.parametrize("kind,down", [("wave", 5), ("ripple", 4)])
def test_wave_and_ripple_keep_more_feet_down(robot, kind, down):
    gp = gait.GaitParams.from_config(robot, kind=kind)
    assert gp.duty >= {"wave": 5 / 6, "ripple": 2 / 3}[kind] - 1e-12
    feet, stance, _, _, gs = run(gp, (0.0, 0.08, 0.0), 900, stop_after=600)
    assert stance.sum(axis=1).min() == down
    assert (~stance).any(axis=0).all()           # every leg steps
    margin = [stability.stability_margin(f, s, np.eye(3)) for f, s in zip(feet, stance)]
    assert min(margin) > 0.03
    assert not gs.active


@pytest.mark.parametrize("leg", range(6))
def test_five_leg_gait_never_lifts_the_failed_leg(robot, leg):
    gp = gait.GaitParams.from_config(robot, failed_leg=leg)
    assert gp.kind == "five_leg"
    feet, stance, _, _, gs = run(gp, (0.0, 0.08, 0.1), 1000, stop_after=700)
    assert not stance[:, leg].any()
    assert np.allclose(feet[:, leg], gp.park)                   # parked, never moves
    assert (gp.park[2] - gp.neutral[(leg + 1) % 6, 2]) > 0.03   # clear of the ground
    assert stance.sum(axis=1).min() >= 4
    others = [i for i in range(6) if i != leg]
    assert (~stance[:, others]).any(axis=0).all()
    margin = [stability.stability_margin(f, s, np.eye(3)) for f, s in zip(feet, stance)]
    assert min(margin) > 0.01
    ik = [kinematics.legs_ik(robot, f) for f in feet]
    assert all(r.ok[s].all() for r, s in zip(ik, stance))


def test_five_leg_needs_a_leg(robot):
    with pytest.raises(ValueError, match="failed leg"):
        gait.gait_offsets("five_leg", -1)
    with pytest.raises(ValueError, match="unknown gait kind"):
        gait.gait_offsets("gallop")


def test_tripod_walk_is_within_joint_limits(robot, tripod):
    feet, stance, _, _, _ = run(tripod, (0.0, 0.12, 0.0), 600, stop_after=400)
    assert all(kinematics.legs_ik(robot, f).all_ok for f in feet)


@pytest.mark.parametrize("swing,control", [("bezier", "matched"), ("bezier", "paper"),
                                           ("semicircle", "matched")])
def test_gait_swing_points_equal_the_reference_curves(robot, swing, control):
    # bit for bit (np.array_equal): the gait's swing foot is bezier.swing_point /
    # semicircle_point from its lift-off point to touchdown_point, and for the Bezier
    # also the textbook cubic(P0, *control_points(...), P3, u) of bezier.py
    gp = gait.GaitParams.from_config(robot.with_arm(swing=swing), kind="tripod")
    gp = dataclasses.replace(gp, config=dataclasses.replace(gp.config, bezier_control=control))
    gs = gait.init_gait(gp)
    vx, vy, wz = 0.02, 0.08, 0.2
    checked = 0
    for k in range(400):
        feet, stance = gait.step(gp, gs, vx, vy, wz, DT)
        if k < 150:
            continue                       # ramp done
        progress = gait.swing_progress(gp, gs)
        for i in np.flatnonzero(~stance):
            u = progress[i]
            p0 = gs.p0[i]
            p3 = gait.touchdown_points(gp, gs.vx, gs.vy, gs.wz)[i]
            if swing == "semicircle":
                ref = bezier.swing_semicircle(p0, p3, gp.height, u)
            else:
                twist = (gs.vx, gs.vy, gs.wz)
                ref = bezier.swing_bezier(p0, p3, gp.height, u, gp.t_swing, twist, control)
                v0 = gait.stance_velocity(gs.vx, gs.vy, gs.wz, p0)
                v3 = gait.stance_velocity(gs.vx, gs.vy, gs.wz, p3)
                p1, p2 = bezier.control_points(p0, p3, gp.height, gp.t_swing, v0, v3, control)
                assert np.array_equal(feet[i], bezier.cubic(p0, p1, p2, p3, u))
            assert np.array_equal(feet[i], ref)
            checked += 1
    assert checked > 100


def test_touchdown_points_and_heights_are_the_swing_end(robot):
    gp = gait.GaitParams.from_config(robot, kind="tripod")
    for vx, vy, wz in ((0.0, 0.0, 0.0), (0.03, -0.1, 0.4), (-0.12, 0.05, -0.52)):
        p = gait.touchdown_points(gp, vx, vy, wz)
        assert p.shape == (6, 3)
        assert np.array_equal(p[:, 2], gait.touchdown_heights(gp))
        for i in range(6):
            assert tuple(p[i]) == gait.touchdown_point(gp.neutral_list[i], vx, vy, wz,
                                                       gp.t_stance)


def test_limit_twist_keeps_its_last_answer_exactly():
    """``gait.limit_twist`` remembers its last answer per gait: a repeated command gets
    the same numbers as a fresh computation, a new one (including -0.0 for 0.0, which
    gives another answer's signs) is computed anew, and a non-finite command still
    raises."""
    import math
    gp = gait.GaitParams.from_config(config.load_robot_config())
    rng = np.random.default_rng(3)
    cmds = [tuple(v) for v in rng.uniform(-0.5, 0.5, (40, 3))]
    cmds += [(0.0, 0.1, 0.0), (-0.0, 0.1, 0.0), (0.0, 0.1, -0.0), (0.0, 0.0, 0.0)]
    for cmd in cmds + cmds[::-1] + [c for c in cmds for _ in range(2)]:
        got = gait.limit_twist(gp, *cmd)
        want = gait._limit_twist(gp, *cmd)
        assert got == want
        assert [math.copysign(1.0, v) for v in got] == [math.copysign(1.0, v) for v in want]
    with pytest.raises(ValueError):
        gait.limit_twist(gp, float("nan"), 0.0, 0.0)
