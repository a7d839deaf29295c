"""Kinematics: FK/IK round trip over the workspace, standing pose, errors, body pose."""
import math

import numpy as np
import pytest
from hypothesis import given, strategies as st

from hexapod.firmware_py import kinematics as kin
from hexapod.firmware_py.config import load_robot_config

ROBOT = load_robot_config()
LIM = ROBOT.joint_limits


def joint_angles():
    return st.tuples(*[st.floats(float(LIM[j, 0]), float(LIM[j, 1]), allow_nan=False)
                       for j in range(3)])


@given(leg=st.integers(0, 5), q=joint_angles())
def test_fk_ik_round_trip_whole_workspace(leg, q):
    """Every foot position the joint-limited leg can reach is solved back to < 1e-9 m."""
    foot = kin.leg_fk(ROBOT, leg, q)
    sol = kin.leg_ik(ROBOT, leg, foot)
    assert np.all(sol >= LIM[:, 0] - 1e-9) and np.all(sol <= LIM[:, 1] + 1e-9)
    assert np.linalg.norm(kin.leg_fk(ROBOT, leg, sol) - foot) < 1e-9


@given(leg=st.integers(0, 5), q=joint_angles())
def test_closed_form_fk_matches_dh_chain(leg, q):
    """The closed form used every tick equals the literal DH chain of eq. (2)."""
    assert np.linalg.norm(kin.leg_fk(ROBOT, leg, q) - kin.leg_fk_dh(ROBOT, leg, q)) < 1e-12


def test_all_legs_ik_round_trip_vectorised():
    rng = np.random.default_rng(7)
    q = rng.uniform(LIM[:, 0], LIM[:, 1], size=(2000, 6, 3))
    worst = 0.0
    for qi in q:
        feet = kin.legs_fk(ROBOT, qi)
        res = kin.legs_ik(ROBOT, feet)
        assert res.all_ok
        worst = max(worst, float(np.abs(kin.legs_fk(ROBOT, res.angles) - feet).max()))
    assert worst < 1e-9


def test_vendor_standing_pose_matches_vendor_geometry():
    """The vendor pose (0, -30, -15) deg with the vendor geometry (issue 2 facts)."""
    feet = kin.legs_fk(ROBOT, np.tile(np.radians([0.0, -30.0, -15.0]), (6, 1)))
    radius = np.hypot(feet[:, 0], feet[:, 1])
    assert np.allclose(-feet[:, 2], 0.0936, atol=0.001)       # ride height ~94 mm
    assert np.allclose(radius[[1, 4]], 0.229, atol=0.001)      # middle legs
    assert np.allclose(radius[[0, 2, 3, 5]], 0.259, atol=0.001)  # corner legs
    # Left/right and front/back symmetry of the stance.
    assert np.allclose(feet[0, :2], [-feet[5, 0], feet[5, 1]])
    assert np.allclose(feet[0, :2], [feet[2, 0], -feet[2, 1]])


def test_configured_standing_pose_is_a_symmetric_reachable_stance():
    feet = kin.standing_feet(ROBOT)
    assert kin.legs_ik(ROBOT, feet).all_ok
    assert np.all(feet[:, 2] < -0.05)
    assert np.allclose(feet[:, 2], feet[0, 2])


def test_roof_stance_has_posture_and_swing_headroom():
    """The configured stance leaves the joints room to lift a foot and tilt the body.

    The vendor pose (0, -30, -15) does not: about 13 mm of corner-foot lift and
    +-5 deg of pitch before the femur limit (documented in config/muto.yaml).
    """
    def room(q_deg):
        feet = kin.legs_fk(ROBOT, np.tile(np.radians(q_deg), (6, 1)))
        lifted = feet.copy()
        lifted[0, 2] += 0.030                       # corner foot 30 mm up
        pivot = [0.0, 0.0, feet[:, 2].mean()]
        tilt = all(kin.body_ik(ROBOT, feet, pivot=pivot, **{k: s * math.radians(8)}).all_ok
                   for k in ("rx", "ry") for s in (-1, 1))
        return kin.legs_ik(ROBOT, lifted).all_ok, tilt
    assert room(np.degrees(ROBOT.standing_pose)) == (True, True)
    assert room([0.0, -30.0, -15.0]) == (False, False)


def test_joint_sign_conventions():
    """Positive femur lowers the femur (foot goes down); positive coxa turns CCW."""
    base = kin.leg_fk(ROBOT, 1, [0.0, 0.0, 0.0])              # right middle leg, all zero
    g = ROBOT.geometry
    # All-zero: coxa straight out, femur horizontal, tibia straight down.
    assert np.allclose(base, [g.legs[1].hip[0] + g.coxa + g.femur, 0.0, -g.tibia])
    assert kin.leg_fk(ROBOT, 1, [0.0, 0.2, 0.0])[2] < base[2]
    assert kin.leg_fk(ROBOT, 1, [0.2, 0.0, 0.0])[1] > 0        # RM points +x: CCW moves foot +y
    assert kin.leg_fk(ROBOT, 4, [0.2, 0.0, 0.0])[1] < 0        # LM points -x: CCW moves foot -y
    # Positive tibia opens the knee: foot moves outward.
    assert kin.leg_fk(ROBOT, 1, [0.0, 0.0, 0.3])[0] > base[0]


def test_unreachable_target_raises_typed_error():
    hip = ROBOT.geometry.legs[1].hip
    with pytest.raises(kin.UnreachableError) as exc:
        kin.leg_ik(ROBOT, 1, hip + [0.5, 0.0, 0.0])
    assert "leg 1" in str(exc.value) and "reach" in str(exc.value)
    assert isinstance(exc.value, kin.IKError)


def test_joint_limit_violation_raises_typed_error():
    # Reachable by femur+tibia, but only with the coxa turned 80 deg.
    hip = ROBOT.geometry.legs[1].hip
    target = hip + 0.2 * np.array([math.cos(math.radians(80)), math.sin(math.radians(80)), 0.0])
    target[2] = -0.09
    with pytest.raises(kin.JointLimitError) as exc:
        kin.leg_ik(ROBOT, 1, target)
    assert "coxa" in str(exc.value)


def test_vectorised_ik_flags_and_stays_finite():
    feet = kin.standing_feet(ROBOT)
    feet[2] += [1.0, 0.0, 0.0]            # far out of reach
    res = kin.legs_ik(ROBOT, feet)
    assert not res.reachable[2] and not res.ok[2]
    assert res.ok[[0, 1, 3, 4, 5]].all()
    assert np.all(np.isfinite(res.angles))
    assert np.all(res.angles >= LIM[:, 0]) and np.all(res.angles <= LIM[:, 1])


def test_nan_target_is_rejected():
    feet = kin.standing_feet(ROBOT)
    feet[0, 0] = float("nan")
    with pytest.raises(ValueError):
        kin.legs_ik(ROBOT, feet)
    with pytest.raises(ValueError):
        kin.leg_ik(ROBOT, 0, [float("nan"), 0, 0])


def test_rotation_matches_paper_eq10_and_inverts():
    rng = np.random.default_rng(3)
    for rx, ry, rz in rng.uniform(-1.2, 1.2, size=(50, 3)):
        r = kin.rotation_xyz(rx, ry, rz)
        assert np.allclose(r, kin.rot_z(rz) @ kin.rot_y(ry) @ kin.rot_x(rx))
        assert np.allclose(kin.angles_xyz(r), [rx, ry, rz])
    # Pitch (about x) positive raises the nose (+y goes up).
    assert kin.rotation_xyz(0.1, 0, 0)[2, 1] > 0


def test_body_pose_keeps_feet_fixed_in_world():
    """Feet from body_pose_feet, mapped back through the body pose, land where they were."""
    feet = kin.standing_feet(ROBOT)
    t = np.array([0.01, -0.02, 0.01])
    pivot = np.array([0.0, 0.0, -0.09])
    rx, ry, rz = 0.08, -0.05, 0.1
    in_body = kin.body_pose_feet(feet, t, rx, ry, rz, pivot)
    r = kin.rotation_xyz(rx, ry, rz)
    back = (in_body - pivot) @ r.T + pivot + t
    assert np.allclose(back, feet, atol=1e-12)
    res = kin.body_ik(ROBOT, feet, t, rx, ry, rz, pivot)
    assert res.all_ok
    assert np.allclose(kin.legs_fk(ROBOT, res.angles), in_body, atol=1e-9)


def test_body_pitch_raises_rear_legs_relative_to_body():
    feet = kin.standing_feet(ROBOT)
    in_body = kin.body_pose_feet(feet, rx=math.radians(5))     # nose up
    assert in_body[0, 2] < feet[0, 2]      # front foot is further below the body
    assert in_body[2, 2] > feet[2, 2]      # rear foot is closer to the body


def test_rotation_rows_are_the_rotation_matrix_rows_exactly():
    """``rotation_rows_xy`` (per-tick code's floats) equals ``rotation_xyz``'s first two
    rows to the bit, on seeded angles."""
    rng = np.random.default_rng(7)
    for rx, ry, rz in rng.uniform(-1.5, 1.5, (200, 3)):
        rows = kin.rotation_rows_xy(rx, ry, rz)
        assert rows == tuple(tuple(r) for r in kin.rotation_xyz(rx, ry, rz)[:2].tolist())
        assert kin.rotation_rows_xy(rx, ry) == tuple(
            tuple(r) for r in kin.rotation_xyz(rx, ry, 0.0)[:2].tolist())


def _solve_leg_reference(robot, i, fx, fy, fz):
    """``_solve_leg`` as it was written before its constants moved into ``_Consts``
    (every bound and product computed in the call): the definition it must equal."""
    g, lim, tol, rtol = robot.geometry, robot.joint_limits.tolist(), kin._LIMIT_TOL, kin._REACH_TOL
    leg = g.legs[i]
    hx, hy, hz = (float(v) for v in leg.hip)
    c, s = math.cos(leg.yaw), math.sin(leg.yaw)
    l1, l2, l3 = float(g.coxa), float(g.femur), float(g.tibia)
    d_min, d_max = abs(l2 - l3), l2 + l3
    dx, dy = fx - hx, fy - hy
    lx, ly, lz = c * dx + s * dy, -s * dx + c * dy, fz - hz
    (c_lo, c_hi), (f_lo, f_hi), (t_lo, t_hi) = lim
    psi = math.atan2(ly, lx)
    r = math.hypot(lx, ly) - l1
    if not c_lo - tol <= psi <= c_hi + tol:
        flip = math.atan2(-ly, -lx)
        if c_lo - tol <= flip <= c_hi + tol:
            psi, r = flip, -math.hypot(lx, ly) - l1
    dist = math.hypot(r, lz)
    reachable = d_min - rtol <= dist <= d_max + rtol
    if not reachable:
        d_safe = min(max(dist, d_min + 1e-9), d_max - 1e-9)
        if dist > 0.0:
            r, lz = r * d_safe / dist, lz * d_safe / dist
        else:
            r = d_safe
        dist = d_safe
    knee = math.acos(min(1.0, max(-1.0, (l2 * l2 + l3 * l3 - dist * dist) / (2.0 * l2 * l3))))
    cos_a = (l2 * l2 + dist * dist - l3 * l3) / (2.0 * l2 * max(dist, 1e-12))
    phi_f = math.atan2(lz, r) + math.acos(min(1.0, max(-1.0, cos_a)))
    qf = (-phi_f + math.pi) % (2.0 * math.pi) - math.pi
    qt = knee - kin.HALF_PI
    ok = (reachable and c_lo - tol <= psi <= c_hi + tol and f_lo - tol <= qf <= f_hi + tol
          and t_lo - tol <= qt <= t_hi + tol)
    return (psi, qf, qt), reachable, ok


def test_the_leg_ik_with_its_constants_once_equals_its_definition_to_the_bit():
    """``_solve_leg`` with the constants from ``_Consts`` gives the same angles and flags,
    bit for bit, as the same formulas evaluated in the call, over seeded targets around
    every leg's workspace (reachable, out of reach, tucked in behind the coxa)."""
    rng = np.random.default_rng(11)
    k = kin._consts(ROBOT)
    feet = kin.standing_feet(ROBOT)
    for i in range(6):
        for d in rng.normal(0.0, 0.06, (300, 3)):
            f = [float(v) for v in feet[i] + d]
            assert kin._solve_leg(k, i, *f) == _solve_leg_reference(ROBOT, i, *f)
