"""Swing curves: endpoints, true peak height h, velocity matching, semicircle baseline."""
import math

import numpy as np
import pytest

from hexapod.firmware_py import bezier

P0 = np.array([0.23, -0.02, -0.094])
P3 = np.array([0.23, 0.025, -0.094])
H = 0.015
T_SW = 0.4
V = np.array([0.0, -0.1125, 0.0])     # stance foot velocity (body frame)


@pytest.mark.parametrize("control", ["matched", "paper"])
def test_bezier_starts_and_ends_exactly_at_the_stance_endpoints(control):
    u = np.array([0.0, 1.0])
    p = bezier.swing_bezier(np.stack([P0, P0]), np.stack([P3, P3]), H, u, T_SW, V, V, control)
    assert np.array_equal(p[0], P0)
    assert np.array_equal(p[1], P3)


@pytest.mark.parametrize("control", ["matched", "paper"])
def test_bezier_peak_equals_h(control):
    u = np.linspace(0.0, 1.0, 20001)
    n = len(u)
    p = bezier.swing_bezier(np.tile(P0, (n, 1)), np.tile(P3, (n, 1)), H, u, T_SW, V, V, control)
    assert p[:, 2].max() - P0[2] == pytest.approx(H, abs=1e-9)
    assert u[np.argmax(p[:, 2])] == pytest.approx(0.5, abs=1e-3)


def test_paper_points_at_h_over_3_would_peak_at_h_over_4():
    # the documented correction: the literal eq. 16-17 inner height h/3 gives h/4
    u = np.linspace(0, 1, 1001)
    z = bezier.cubic(np.zeros(1), np.full(1, H / 3), np.full(1, H / 3), np.zeros(1), u)[:, 0]
    assert z.max() == pytest.approx(H / 4, rel=1e-6)


def test_matched_control_points_make_horizontal_velocity_continuous():
    p1, p2 = bezier.control_points(P0, P3, H, T_SW, V, V, "matched")
    v_lift = bezier.cubic_derivative(P0, p1, p2, P3, np.array(0.0)) / T_SW
    v_touch = bezier.cubic_derivative(P0, p1, p2, P3, np.array(1.0)) / T_SW
    assert np.allclose(v_lift[:2], V[:2], atol=1e-12)
    assert np.allclose(v_touch[:2], V[:2], atol=1e-12)


def test_paper_control_points_jump_in_horizontal_velocity():
    p1, p2 = bezier.control_points(P0, P3, H, T_SW, control="paper")
    v_lift = bezier.cubic_derivative(P0, p1, p2, P3, np.array(0.0)) / T_SW
    assert v_lift[1] > 0 > V[1]      # forward at lift-off while the stance foot moved back


def test_semicircle_endpoints_height_and_zero_end_velocity():
    u = np.linspace(0.0, 1.0, 2001)
    n = len(u)
    p = bezier.swing_semicircle(np.tile(P0, (n, 1)), np.tile(P3, (n, 1)), H, u)
    assert np.allclose(p[0], P0) and np.allclose(p[-1], P3)
    assert p[:, 2].max() - P0[2] == pytest.approx(H, abs=1e-9)
    # horizontal velocity ~0 at the ends (body frame): a jump from the stance velocity
    du = u[1] - u[0]
    v0 = (p[1, 1] - p[0, 1]) / (du * T_SW)
    assert abs(v0) < 0.01 * abs(V[1])
    # and a clearly non-zero vertical velocity at lift-off (pi h / T)
    vz0 = (p[1, 2] - p[0, 2]) / (du * T_SW)
    assert vz0 == pytest.approx(math.pi * H / T_SW, rel=1e-3)


def test_unknown_control_mode_is_a_clear_error():
    with pytest.raises(ValueError, match="unknown Bezier control"):
        bezier.control_points(P0, P3, H, T_SW, V, V, "quintic")
    with pytest.raises(ValueError, match="needs the stance velocities"):
        bezier.control_points(P0, P3, H, T_SW, control="matched")
