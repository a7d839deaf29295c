"""Support polygon and McGhee-Frank stability margin: hand-checked cases."""
import math

import numpy as np
import pytest

from hexapod.firmware_py.kinematics import rotation_xyz, standing_feet
from hexapod.firmware_py.stability import (NO_SUPPORT, convex_polygon, polygon_margin,
                                           stability_margin)


def _area(poly):
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def test_convex_hull_is_ccw_and_drops_inner_and_collinear_points():
    pts = [(0, 0), (1, 0), (0.5, 0), (1, 1), (0, 1), (0.5, 0.5), (0, 0), (0.2, 0.7)]
    hull = convex_polygon(pts)
    assert hull.shape == (4, 2)
    assert _area(hull) == pytest.approx(1.0)          # positive = counter-clockwise
    assert {tuple(p) for p in hull} == {(0, 0), (1, 0), (1, 1), (0, 1)}


def test_margin_inside_outside_and_corner():
    sq = convex_polygon([(0, 0), (2, 0), (2, 2), (0, 2)])
    assert polygon_margin((1, 1), sq) == pytest.approx(1.0)
    assert polygon_margin((0.3, 1.5), sq) == pytest.approx(0.3)
    assert polygon_margin((2, 1), sq) == pytest.approx(0.0)
    assert polygon_margin((3, 1), sq) == pytest.approx(-1.0)          # beside an edge
    assert polygon_margin((3, 3), sq) == pytest.approx(-math.sqrt(2))  # beyond a corner


def test_degenerate_polygons_have_no_support():
    assert polygon_margin((0, 0), convex_polygon([(0, 0), (1, 0)])) == NO_SUPPORT
    assert polygon_margin((0, 0), convex_polygon([(0, 0), (1, 0), (2, 0)])) == NO_SUPPORT


def test_tripod_equilateral_inradius():
    r = 0.2
    feet = np.zeros((6, 3))
    for i, ang in enumerate(np.radians([90, 210, 330, 30, 150, 270])):
        feet[i] = (r * math.cos(ang), r * math.sin(ang), -0.09)
    stance = np.array([1, 1, 1, 0, 0, 0], bool)
    # CoG at the centroid: inradius = r / 2
    assert stability_margin(feet, stance, np.eye(3)) == pytest.approx(r / 2)
    # CoG shifted 3 cm towards the vertex at 90 deg: distances to the two side edges shrink
    m = stability_margin(feet, stance, np.eye(3), cog_body=(0.0, 0.03, 0.0))
    assert m == pytest.approx(r / 2 - 0.03 * math.sin(math.radians(30)))
    # outside behind the base edge (y = -r/2): negative, Euclidean
    assert stability_margin(feet, stance, np.eye(3), cog_body=(0.0, -r / 2 - 0.01, 0.0)) \
        == pytest.approx(-0.01)


def test_tilt_shifts_projection_by_height_times_sine():
    a, h = 0.15, 0.09
    feet = np.array([[a, a, -h], [a, -a, -h], [-a, -a, -h], [-a, a, -h],
                     [0, 0, -h], [0, 0, -h]])
    stance = np.array([1, 1, 1, 1, 0, 0], bool)
    for th in np.radians([0, 5, 18.4, 26.6]):
        r = rotation_xyz(th, 0, 0)                 # nose up
        want = min(a, math.cos(th) * a - math.sin(th) * h)
        assert stability_margin(feet, stance, r) == pytest.approx(want, abs=1e-12)
        r = rotation_xyz(0, th, 0)                 # right side down
        want = min(a, math.cos(th) * a - math.sin(th) * h)
        assert stability_margin(feet, stance, r) == pytest.approx(want, abs=1e-12)


def test_margin_ignores_yaw(robot):
    feet = standing_feet(robot)
    stance = np.array([1, 0, 1, 0, 1, 0], bool)
    base = stability_margin(feet, stance, rotation_xyz(0.2, -0.1, 0.0))
    for yaw in np.radians([-170, -45, 10, 90, 135]):
        assert stability_margin(feet, stance, rotation_xyz(0.2, -0.1, yaw)) == \
            pytest.approx(base, abs=1e-12)


def test_standing_tripod_margin_is_positive_and_less_than_six_feet(robot):
    feet = standing_feet(robot)
    six = stability_margin(feet, np.ones(6, bool), np.eye(3))
    tri_a = stability_margin(feet, np.array([1, 0, 1, 0, 1, 0], bool), np.eye(3))
    tri_b = stability_margin(feet, np.array([0, 1, 0, 1, 0, 1], bool), np.eye(3))
    assert 0 < tri_a < six and tri_a == pytest.approx(tri_b)


def test_fewer_than_three_stance_feet():
    feet = np.random.default_rng(0).uniform(-0.2, 0.2, (6, 3))
    assert stability_margin(feet, np.array([1, 1, 0, 0, 0, 0], bool), np.eye(3)) == NO_SUPPORT
    assert stability_margin(feet, np.zeros(6, bool), np.eye(3)) == NO_SUPPORT


def test_robot_cog_all_zero_pose_by_hand(robot):
    from hexapod.firmware_py.stability import robot_cog
    g, m = robot.geometry, robot.mass
    want = np.asarray(m.cog_offset, float) * m.body
    for leg in g.legs:
        u = np.array([math.cos(leg.yaw), math.sin(leg.yaw), 0.0])
        hip = np.asarray(leg.hip, float)
        want = want + m.coxa * (hip + 0.5 * g.coxa * u) \
            + m.femur * (hip + (g.coxa + 0.5 * g.femur) * u) \
            + m.tibia * (hip + (g.coxa + g.femur) * u + np.array([0, 0, -0.5 * g.tibia]))
    want /= m.total
    assert np.allclose(robot_cog(robot, np.zeros((6, 3))), want, atol=1e-12)
    with pytest.raises(ValueError, match="shape"):
        robot_cog(robot, np.zeros((6, 2)))
