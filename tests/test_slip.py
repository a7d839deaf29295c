"""Slip detection (slip.py): the IMU's acceleration down the fall line against the gait.

A 30 deg roof rising along +y; the body on it (rx = 30 deg). The IMU sample is
the specific force f = R^T (a - g) of a body accelerating by ``a`` (world).
"""
import dataclasses
import math

import numpy as np
import pytest

from hexapod.firmware_py import kinematics, slip, slope, supervisor as sv
from hexapod.firmware_py.config import load_robot_config

G = 9.80665
ROOF = math.radians(30.0)
R = kinematics.rotation_xyz(ROOF, 0.0, 0.0)              # body -> world, on the roof
DOWN = np.array([0.0, -math.cos(ROOF), -math.sin(ROOF)])  # the fall line, world
SUPPORT = slope.support(tuple(R[2]), slope.E_Z, 0.0, 0.0)   # the body parallel to the roof
P = load_robot_config().supervisor
DT = 0.01


def run(accel_world, seconds, walking=False, vy=0.0, sup=SUPPORT, noise=0.0, seed=0):
    """Feed ``accel_world(t)`` (world, m/s^2, gravity excluded) for ``seconds``; the first
    time the detector says sliding, or None."""
    rng = np.random.default_rng(seed)
    s = slip.SlipState()
    for k in range(int(round(seconds / DT))):
        t = k * DT
        a = np.asarray(accel_world(t), float)
        f = R.T @ (a + np.array([0.0, 0.0, G])) + noise * rng.normal(size=3)
        if slip.update(P, s, f, R.tolist(), 0.0, vy(t) if callable(vy) else vy, walking,
                       sup.fall_line, DT):
            return t
    return None


def test_standing_still_on_a_roof_with_imu_noise_is_no_slip():
    assert run(lambda t: np.zeros(3), 20.0, noise=0.05) is None
    # a steady accelerometer bias (a tilt error of ~2 deg) is not a slide either
    assert run(lambda t: 0.35 * DOWN, 20.0) is None


def test_a_slide_from_standing_is_caught_within_0_6_s():
    # 6/12 at mu 0.45: a = g (sin - mu cos) ~ 0.4 m/s^2 down the fall line, from t = 4 s
    onset = 4.0
    t = run(lambda t: 0.4 * DOWN if t >= onset else np.zeros(3), 7.0)
    assert t is not None and onset < t < onset + 0.6, t     # 0.51 s


def test_walking_needs_a_harder_slide_than_standing():
    """Walking, the gait's sway and the attitude filter's lag over a crease read as
    accelerations: the limit is slip_distance_mm, not slip_distance_still_mm."""
    slow = lambda t: 0.4 * DOWN if t >= 3.0 else np.zeros(3)       # noqa: E731
    assert run(slow, 6.0, walking=True) is None
    t = run(slow, 6.0)                      # the same standing still for 3 s: caught
    assert t is not None and 3.0 < t < 3.6, t
    hard = lambda t: 2.0 * DOWN if t >= 3.0 else np.zeros(3)       # noqa: E731
    t = run(hard, 6.0, walking=True)
    assert t is not None and 3.0 < t < 3.7, t         # 0.56 s


def test_the_commanded_walk_down_the_roof_is_no_slip():
    """Walking downhill: the gait's own acceleration (its velocity ramp, 0.1 m/s^2) is
    explained by the commanded twist (body -y is downhill here)."""
    def vy(t):
        return -min(0.1, 0.1 * t)

    def accel(t):
        return (0.1 if t < 1.0 else 0.0) * (R @ np.array([0.0, -1.0, 0.0]))
    assert run(accel, 6.0, walking=True, vy=vy) is None


def test_no_fall_line_no_slip():
    flat = slope.support((0.0, 0.0, 1.0), slope.E_Z, 0.0, 0.0)
    assert flat.fall_line == (0.0, 0.0, 0.0, 0.0)
    assert run(lambda t: 3.0 * DOWN, 5.0, sup=flat) is None


def test_the_supervisor_latches_slip_as_a_hold():
    s = sv.init_supervisor()
    obs = sv.Observation(attitude_valid=True, on_feet=True, margin=0.05, voltage=8.0)
    d = sv.supervise(P, s, obs._replace(sliding=True, slip=0.09))
    assert d.action == sv.HOLD and "slip" in d.latched
    d = sv.supervise(P, s, obs)
    assert d.action == sv.HOLD                         # latched until the operator's reset
    sv.clear_faults(s)
    assert sv.supervise(P, s, obs).action == sv.NONE


def test_beyond_the_rating_only_the_uphill_walk_is_kept():
    sup = SUPPORT
    assert np.allclose(sup.downhill, (0.0, -1.0))
    assert np.allclose(slope.uphill_only(sup, 0.0, 0.1), (0.0, 0.1))      # uphill
    assert np.allclose(slope.uphill_only(sup, 0.05, 0.1), (0.0, 0.1))     # diagonally up
    assert slope.uphill_only(sup, 0.05, -0.1) == (0.0, 0.0)               # across and down
    assert slope.uphill_only(sup, 0.1, 0.0) == (0.0, 0.0)                 # along the contour
    assert slope.uphill_only(sup, 0.0, -0.1) == (0.0, 0.0)                # straight down


def test_how_much_a_walk_crosses_the_fall_line():
    sup = SUPPORT
    assert slope.across(sup, 0.1, 0.0) == pytest.approx(1.0)              # along the contour
    assert slope.across(sup, 0.05, -0.05) == pytest.approx(math.sqrt(0.5))   # diagonal
    assert slope.across(sup, 0.0, -0.1) == pytest.approx(0.0, abs=1e-12)  # straight down
    assert slope.across(sup, 0.0, 0.0) == 0.0                             # no walk
    assert slope.across(slope.LEVEL, 0.1, 0.0) == 0.0                     # level: no line


def test_support_plane_of_a_compensated_body_is_the_roof():
    """The posture compensation levels the body by 11 deg on a 30 deg roof: the body is
    tilted 19 deg against gravity, 11 deg against its feet; the roof is 30 deg."""
    comp = math.radians(-11.0)
    Rb = kinematics.rotation_xyz(ROOF + comp, 0.0, 0.0)
    sup = slope.support(tuple(Rb[2]), slope.E_Z, comp, 0.0)
    assert abs(sup.tilt - math.radians(11.0)) < 1e-9
    assert abs(sup.pitch - ROOF) < 1e-9
    assert np.allclose(sup.downhill, (0.0, -1.0))
    # the fall line in the body frame, rotated to the world, is the roof's
    dx, dy, dz, h = sup.fall_line
    assert np.allclose(Rb @ np.array([dx, dy, dz]), DOWN) and abs(h - math.sin(ROOF)) < 1e-9


def test_support_normal_is_fitted_through_uneven_feet():
    feet = np.array([[0.1, 0.1, -0.09], [0.1, -0.1, -0.11], [-0.1, 0.1, -0.09],
                     [-0.1, -0.1, -0.11], [0.0, 0.15, -0.085], [0.0, -0.15, -0.115]])
    n = slope.support_normal(feet, np.ones(6, bool))
    assert abs(math.degrees(math.atan2(-n[1], n[2])) - math.degrees(math.atan(0.1))) < 1e-6
    assert np.allclose(slope.support_normal(feet, np.array([1, 1, 0, 0, 0, 0], bool)), slope.E_Z)


def test_config_limits_are_the_documented_ones():
    # the walking limit is above every normal walk measured (docs/method.md), the
    # standing one below the slowest slide from standing
    assert P.slip_distance > P.slip_distance_still
    q = dataclasses.replace(P, slip_distance_still=P.slip_distance)
    s = slip.SlipState()
    s.dist = s.dist_still = 0.5 * (P.slip_distance + P.slip_distance_still)
    assert slip.over(P, s) and not slip.over(q, s)
    s.dist_still = 0.0
    assert not slip.over(P, s)
