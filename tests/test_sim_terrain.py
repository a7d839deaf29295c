"""Terrain library: surface heights match the specification and the MuJoCo geometry."""
import math

import numpy as np
import pytest

from hexapod.sim_hal import TERRAIN_NAMES, make_terrain


def _ray_heights(terrain, xs, ys):
    mujoco = pytest.importorskip("mujoco")
    from hexapod.sim_hal.model import terrain_xml
    xml = "<mujoco><worldbody>%s</worldbody></mujoco>" % terrain_xml(terrain).replace(
        'material="grid" ', "")
    m = mujoco.MjModel.from_xml_string(xml)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    out = []
    gid = np.zeros(1, np.int32)
    for x, y in zip(xs, ys):
        dist = mujoco.mj_ray(m, d, np.array([x, y, 5.0]), np.array([0, 0, -1.0]), None, 1, -1, gid)
        out.append(5.0 - dist)
    return np.array(out)


def _samples(terrain, n=300, seed=1):
    rng = np.random.default_rng(seed)
    y0, y1 = terrain.y_range
    if not math.isfinite(y0):
        y0, y1 = -2.0, 2.0
    xr = terrain.x_range if math.isfinite(terrain.x_range[0]) else (-2.0, 2.0)
    return rng.uniform(xr[0] + 0.01, xr[1] - 0.01, n), rng.uniform(y0 + 0.01, y1 - 0.01, n)


@pytest.mark.parametrize("name", TERRAIN_NAMES)
def test_height_function_matches_mujoco_geometry(name):
    t = make_terrain(name)
    xs, ys = _samples(t)
    # stay 2 mm clear of vertical faces (step, bump walls), where a ray may hit either side
    z_ray = _ray_heights(t, xs, ys)
    z = t.height(xs, ys)
    near = np.zeros(len(xs), bool)
    for dx in (-0.002, 0.002):
        for dy in (-0.002, 0.002):
            near |= np.abs(t.height(xs + dx, ys + dy) - z) > 2.5e-3   # slopes move < 1.2 mm
    assert (~near).sum() > 200
    assert np.abs(z_ray - z)[~near].max() < 1e-6


@pytest.mark.parametrize("n,deg", [(2, 9.46), (4, 18.43), (6, 26.57)])
def test_roof_pitches(n, deg):
    t = make_terrain("pitch-%d/12" % n)
    assert math.isclose(t.params["angle_deg"], deg, abs_tol=0.01)
    y = np.linspace(t.y_range[0] + 1e-3, t.y_range[1] - 1e-3, 50)
    assert np.allclose(t.height(0.3, y), y * n / 12.0, atol=1e-12)
    # 3.0 m along the slope, 2.0 m across
    assert math.isclose(t.y_range[1] / math.cos(math.atan(n / 12)), 3.0)
    assert t.x_range == (-1.0, 1.0)
    assert t.friction == 0.8
    # the start is on the roof, well inside the platform; the goal line is ahead of it
    assert 0.3 < t.start[1] < t.goal_y < t.y_range[1] - 0.3
    assert t.start[2] == 0.0
    # off the platform: the floor, one eave below
    assert t.height(1.5, 1.0) == -1.0


def test_pitch_by_angle_and_any_n():
    assert math.isclose(make_terrain("pitch-20deg").slope_angle(0.5), math.radians(20))
    assert math.isclose(make_terrain("pitch-3/12").slope_angle(0.5), math.atan(0.25))


def test_ridge_is_a_30_degree_convex_crease():
    t = make_terrain("ridge")
    yt = t.start[1] + 0.4
    assert math.isclose(t.goal_y, yt + 0.4)
    a0, a1 = t.slope_angle(yt - 0.1), t.slope_angle(yt + 0.1)
    assert math.isclose(math.degrees(a0 - a1), 30.0)
    assert math.isclose(math.degrees(a0), 15.0)
    zt = float(t.height(0, yt))
    assert math.isclose(zt, yt * math.tan(math.radians(15)))
    for dy in (0.05, 0.2, 0.35):
        assert math.isclose(float(t.height(0.2, yt + dy)), zt - dy * math.tan(math.radians(15)))
        assert math.isclose(float(t.height(-0.2, yt - dy)), zt - dy * math.tan(math.radians(15)))


def test_valley_is_a_135_degree_concave_crease():
    t = make_terrain("valley")
    yt = t.start[1] + 0.4
    n0 = t.normal(0, yt - 0.1)
    n1 = t.normal(0, yt + 0.1)
    # dihedral through the air = 180 - angle between the normals
    dihedral = 180 - math.degrees(math.acos(float(n0 @ n1)))
    assert math.isclose(dihedral, 135.0)
    zt = float(t.height(0, yt))
    for dy in (0.05, 0.3):
        assert float(t.height(0, yt + dy)) > zt and float(t.height(0, yt - dy)) > zt
        assert math.isclose(float(t.height(0, yt + dy)) - zt, dy * math.tan(math.radians(22.5)))


def test_flashing_is_a_10_mm_step():
    t = make_terrain("flashing")
    yt = t.start[1] + 0.4
    assert float(t.height(0, yt - 1e-4)) == 0.0
    assert math.isclose(float(t.height(0, yt + 1e-4)), 0.010)
    assert math.isclose(float(make_terrain("flashing", height=0.02).height(0, yt + 0.1)), 0.02)


def test_rough_is_seeded_and_leaves_the_start_clean():
    a, b, c = make_terrain("rough", seed=3), make_terrain("rough", seed=3), make_terrain("rough", seed=4)
    assert [bx.pos for bx, _, _ in a.bumps] == [bx.pos for bx, _, _ in b.bumps]
    assert [bx.pos for bx, _, _ in a.bumps] != [bx.pos for bx, _, _ in c.bumps]
    xs, ys = _samples(a, 2000)
    dz = a.height(xs, ys) - ys * math.tan(a.slope_angle(1.0))
    assert dz.min() >= 0 and 0.004 < dz.max() <= 0.021
    sx, sy = np.meshgrid(np.linspace(-0.3, 0.3, 30), a.start[1] + np.linspace(-0.25, 0.25, 30))
    plane = sy * math.tan(a.slope_angle(1.0))
    assert np.allclose(a.height(sx, sy), plane)


def test_flat():
    t = make_terrain("flat")
    assert np.all(t.height(np.array([-5.0, 3.0]), np.array([7.0, -2.0])) == 0.0)
    assert t.start == (0.0, 0.0, 0.0) and t.goal_y > 0


def test_bad_names_and_parameters_are_clear():
    with pytest.raises(ValueError, match="unknown terrain 'roof'"):
        make_terrain("roof")
    with pytest.raises(ValueError, match="unknown parameter.*bogus"):
        make_terrain("ridge", bogus=1)
    with pytest.raises(ValueError, match="valley"):
        make_terrain("valley", angle=45)
    with pytest.raises(ValueError, match="pitch"):
        make_terrain("pitch-80deg")


@pytest.mark.parametrize("name", TERRAIN_NAMES)
def test_every_scene_describes_itself(name):
    t = make_terrain(name)
    assert t.describe().startswith(name)


# ------------------------------------------------------------ the transition family (sweep)

FAMILY = [("ridge", 10, "level", 0), ("ridge", 45, "level", 0), ("ridge", 10, "4/12", 0),
          ("ridge", 45, "4/12", 45), ("valley", 135, "level", 0), ("valley", 175, "level", 45),
          ("valley", 135, "4/12", 0), ("valley", 175, "4/12", 0), ("step", 5, "level", 0),
          ("step", -30, "level", 0), ("step", 30, "4/12", 0), ("step", -30, "4/12", 45),
          ("step", -5, "4/12", 0)]


@pytest.mark.parametrize("kind,value,roof,yaw", FAMILY)
def test_family_height_matches_mujoco_geometry(kind, value, roof, yaw):
    from hexapod.sim_hal import family_scene
    t = family_scene(kind, value, roof, yaw)
    xs, ys = _samples(t, 400)
    yt = t.start[1] + 0.4
    # and densely across the transition, where a riser or crease is
    xs = np.r_[xs, np.linspace(-0.5, 0.5, 200)]
    ys = np.r_[ys, np.linspace(yt - 0.03, yt + 0.03, 200)]
    z_ray = _ray_heights(t, xs, ys)
    z = t.height(xs, ys)
    near = np.zeros(len(xs), bool)
    for dx in (-0.002, 0.002):
        for dy in (-0.002, 0.002):
            near |= np.abs(t.height(xs + dx, ys + dy) - z) > 8e-3   # a riser is 3:1 steep
    assert (~near).sum() > 450
    assert np.abs(z_ray - z)[~near].max() < 1e-6


def test_step_down_on_a_pitch_shows_its_riser_to_a_ray():
    t = make_terrain("flashing", height=-0.03, pitch=math.degrees(math.atan(4 / 12)))
    yt = t.start[1] + 0.4
    ys = yt + np.linspace(0.0005, 0.012, 40)        # the riser band: 30 mm x tan(18.4 deg)
    z = t.height(np.zeros_like(ys), ys)
    below = t.segments[1].z(ys)
    assert (z > below + 1e-4).sum() > 20            # the ramp is above the lower roof there
    assert np.abs(_ray_heights(t, np.zeros_like(ys), ys) - z).max() < 1e-6


def test_family_level_members_are_the_named_scenes():
    from hexapod.sim_hal import family_scene
    for (kind, value), name in ((("ridge", 30), "ridge"), (("valley", 135), "valley"),
                                (("step", 10), "flashing")):
        a, b = family_scene(kind, value), make_terrain(name)
        assert a.segments == b.segments and a.boxes == b.boxes and a.start == b.start
        assert a.describe() == b.describe()


def test_family_pitched_and_step_down_geometry():
    from hexapod.sim_hal import family_scene
    pitch = math.atan(4 / 12)
    r = family_scene("ridge", 20, "4/12")
    assert math.isclose(r.segments[0].angle, pitch)
    assert math.isclose(math.degrees(r.segments[0].angle - r.segments[1].angle), 20)
    v = family_scene("valley", 150, "4/12")
    n0, n1 = v.normal(0, 0.5), v.normal(0, 1.1)
    assert math.isclose(math.degrees(v.segments[0].angle), -math.degrees(pitch))
    assert math.isclose(180 - math.degrees(math.acos(float(n0 @ n1))), 150)
    s = family_scene("step", -20)
    yt = s.start[1] + 0.4
    assert float(s.height(0, yt - 1e-4)) == 0.0
    assert math.isclose(float(s.height(0, yt + 1e-4)), -0.020)
    sp = family_scene("step", -20, "4/12")
    assert math.isclose(float(sp.height(0, yt + 0.1)), (yt + 0.1) / 3 - 0.020)


def test_oblique_start_walks_diagonally_across_the_platform():
    from hexapod.sim_hal import family_scene
    t = family_scene("ridge", 30, "4/12", yaw=45)
    x0, y0, yaw = t.start
    plan = math.atan(math.tan(yaw) / math.cos(math.atan(4 / 12)))    # 46.5 deg in plan
    assert math.isclose(yaw, math.radians(45)) and math.isclose(x0, 0.4 * math.tan(plan))
    # same crease and lines as the straight scene
    s = family_scene("ridge", 30, "4/12")
    assert t.segments == s.segments and t.goal_y == s.goal_y and y0 == s.start[1]
    rot = t.start_rotation()
    fwd = rot[:, 1]
    # in the roof face the walking direction is at 45 deg to the crease (along x)
    assert math.isclose(math.degrees(math.acos(-float(fwd[0]))), 45.0, abs_tol=1e-9)
    assert math.isclose(math.atan2(-fwd[0], fwd[1]), plan, abs_tol=1e-9)
    assert np.allclose(rot[:, 2], t.normal(x0, y0))         # body z along the roof normal
    # the diagonal from the start line to the goal line is centred on the platform
    end_x = x0 - (t.goal_y - y0) * math.tan(plan)
    assert math.isclose(end_x, -x0) and x0 + 0.35 < 1.0 and t.x_range == (-1.0, 1.0)


def test_family_bad_values_are_clear():
    from hexapod.sim_hal import family_scene
    for args, match in ((("ridge", 60), "ridge 60 outside"), (("valley", 120), "valley"),
                        (("step", 0), "not 0"), (("step", 40), "step 40"),
                        (("dome", 1), "kind"), (("ridge", 30, "6/12"), "roof")):
        with pytest.raises(ValueError, match=match):
            family_scene(*args)
    with pytest.raises(ValueError, match="yaw"):
        make_terrain("ridge", yaw=80)
    with pytest.raises(ValueError, match="height"):
        make_terrain("flashing", height=0.0)
