"""Fuzzy gain scheduler (paper tables 2-3): peaks, continuity, the large-error rule."""
import itertools

import numpy as np
import pytest

from hexapod.firmware_py.fuzzy import FuzzyGainScheduler, memberships

PEAKS = (-1.0, -0.5, 0.0, 0.5, 1.0)
KEYS = ("kp_x", "kd_x", "kp_y", "kd_y")


@pytest.fixture(scope="module")
def sched(robot):
    return FuzzyGainScheduler(robot.posture)


def _table_value(robot, key, row, col):
    return robot.posture.levels[key][int(robot.posture.rules[row][col]) - 1]


@pytest.mark.parametrize("row,col", list(itertools.product(range(5), range(5))))
def test_gains_at_membership_peaks_equal_table_values(robot, sched, row, col):
    p = robot.posture
    e = PEAKS[col] * p.error_range
    de = PEAKS[row] * p.rate_range
    # x axis driven by (e, de), y axis too (own-axis pairing)
    kp_x, kd_x, kp_y, kd_y = sched.gains(e, de, e, de)
    got = dict(kp_x=kp_x, kd_x=kd_x, kp_y=kp_y, kd_y=kd_y)
    for key in KEYS:
        assert got[key] == pytest.approx(_table_value(robot, key, row, col), abs=1e-12), key


def test_table_values_come_from_config_levels(robot, sched):
    # centre of the table is level 4 (up-up-up-up), corners level 1
    assert sched.gains(0, 0, 0, 0) == pytest.approx((0.20, 0.15, 0.50, 0.15))
    r, q = robot.posture.error_range, robot.posture.rate_range
    assert sched.gains(r, q, -r, -q) == pytest.approx((0.05, 0.05, 0.20, 0.05))


def test_matches_explicit_rule_base(robot, sched):
    rng = np.random.default_rng(1)
    p = robot.posture
    for _ in range(500):
        e_x, e_y = rng.uniform(-1.5, 1.5, 2) * p.error_range
        de_x, de_y = rng.uniform(-1.5, 1.5, 2) * p.rate_range
        fast = sched.gains(e_x, de_x, e_y, de_y)
        ref = sched.gains_rule_base(e_x, de_x, e_y, de_y)
        assert fast == pytest.approx(ref, abs=1e-12)


def test_output_is_continuous(robot, sched):
    p = robot.posture
    u = np.linspace(-1.3, 1.3, 26001)   # step 1e-4 of the range
    vals = np.array([sched.gains(x * p.error_range, 0.3 * p.rate_range,
                                 x * p.error_range, -0.2 * p.rate_range) for x in u])
    # the largest table step between neighbouring peaks is 0.15 over 0.5 units of u
    max_slope = 0.15 / 0.5
    assert np.max(np.abs(np.diff(vals, axis=0))) <= max_slope * 1e-4 * 1.0001
    # no jump across a set peak / cell boundary
    for peak in PEAKS[1:-1]:
        lo = sched.gains(peak * p.error_range - 1e-12, 0, 0, 0)
        hi = sched.gains(peak * p.error_range + 1e-12, 0, 0, 0)
        assert lo == pytest.approx(hi, abs=1e-9)


def test_large_errors_get_smaller_gains(robot, sched):
    p = robot.posture
    for sign in (1.0, -1.0):
        es = sign * np.linspace(0.0, 2.0, 81) * p.error_range
        g = np.array([sched.gains(e, 0.0, e, 0.0) for e in es])
        assert np.all(np.diff(g, axis=0) <= 1e-12)          # non-increasing in |e|
        assert np.all(g[-1] < g[0])                          # strictly smaller at the edge
    # the same for the error rate
    ds = np.linspace(0.0, 2.0, 81) * p.rate_range
    g = np.array([sched.gains(0.0, d, 0.0, d) for d in ds])
    assert np.all(np.diff(g, axis=0) <= 1e-12) and np.all(g[-1] < g[0])
    # shoulders saturate beyond the universe
    assert sched.gains(3 * p.error_range, 0, 0, 0) == sched.gains(p.error_range, 0, 0, 0)


def test_pairing_own_axis_and_cross_axis(robot):
    p = robot.posture
    own = FuzzyGainScheduler(p)
    x_only = own.gains(0.0, 0.0, p.error_range, 0.0)
    assert x_only[:2] == pytest.approx((0.20, 0.15))        # x gains ignore e_y
    assert x_only[2] == pytest.approx(0.40)                 # y gains see e_y (level 3)

    class Cross:
        pass
    cross_cfg = Cross()
    cross_cfg.__dict__.update(dict(rules=p.rules, levels=p.levels, error_range=p.error_range,
                                   rate_range=p.rate_range, pairing="cross_axis"))
    cross = FuzzyGainScheduler(cross_cfg)
    g = cross.gains(0.0, 0.0, p.error_range, 0.0)
    assert g[0] == pytest.approx(0.15) and g[2] == pytest.approx(0.50)


def test_memberships_partition_of_unity():
    for u in np.linspace(-2, 2, 401):
        mu = memberships(u)
        assert sum(mu) == pytest.approx(1.0)
        assert sum(1 for m in mu if m > 0) <= 2
    assert memberships(0.25) == pytest.approx((0, 0, 0.5, 0.5, 0))


def test_bad_rule_table_is_rejected(robot):
    class Bad:
        pass
    bad = Bad()
    bad.__dict__.update(dict(rules=[[1, 2, 3]], levels=robot.posture.levels,
                             error_range=0.03, rate_range=0.1))
    with pytest.raises(ValueError, match="rules"):
        FuzzyGainScheduler(bad)


def test_nan_input_gets_the_most_cautious_gains(robot, sched):
    r = robot.posture.error_range
    assert sched.gains(float("nan"), 0.0, 0.0, 0.0)[:2] == sched.gains(r, 0.0, 0.0, 0.0)[:2]
