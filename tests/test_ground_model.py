"""The ground model (firmware_py/ground_model.py): facets from touch-downs, crease and
step shapes, wrong contacts, leg odometry; and its use by touch-down."""
import math

import numpy as np
import pytest

from hexapod.firmware_py import body_pose, config, gait, ground_model, touchdown
from hexapod.firmware_py.footholds import FootholdObservation, FootholdQuery


@pytest.fixture(scope="module")
def cfg():
    return config.load_robot_config().with_touchdown(enabled=True).with_ground_model(
        enabled=True)


def _plane(a_deg, z0=0.0, y0=0.0):
    t = math.tan(math.radians(a_deg))
    return lambda x, y: z0 + t * (np.asarray(y) - y0)


def _touchdowns(rng, n, y_lo, y_hi, surface, noise=0.001):
    x = rng.uniform(-0.25, 0.25, n)
    y = np.sort(rng.uniform(y_lo, y_hi, n))
    return np.c_[x, y, surface(x, y) + rng.normal(0.0, noise, n)]


def test_a_plane_is_recovered_from_noisy_touchdowns(cfg):
    rng = np.random.default_rng(1)
    m = ground_model.GroundModel(cfg.ground_model)
    roof = _plane(15.0)
    m.add_plane(_touchdowns(rng, 6, -0.2, 0.2, roof))
    m.add(_touchdowns(rng, 18, 0.2, 0.6, roof))
    assert len(m.facets) == 1
    assert math.degrees(math.atan(m.facets[0].coef[2])) == pytest.approx(15.0, abs=1.0)
    q = np.c_[rng.uniform(-0.2, 0.2, 20), rng.uniform(0.0, 0.8, 20)]
    assert np.abs(m.height(q) - roof(q[:, 0], q[:, 1])).max() < 0.004


def _crease(a0, a1, y_c=0.5):
    t0, t1 = math.tan(math.radians(a0)), math.tan(math.radians(a1))
    return lambda x, y: np.where(np.asarray(y) < y_c, t0 * np.asarray(y),
                                 t0 * y_c + t1 * (np.asarray(y) - y_c))


@pytest.mark.parametrize("a0, a1, shape", [(15.0, -15.0, 1), (-22.5, 22.5, -1)])
def test_a_crease_is_recovered_and_its_shape_decides_between_the_faces(cfg, a0, a1, shape):
    """A ridge (+15 / -15 deg) and a valley (135 deg): two facets, each face predicted
    within a few mm, the lower plane between them at the ridge, the higher at the
    valley (the crease line itself is where the planes cross)."""
    rng = np.random.default_rng(2)
    roof = _crease(a0, a1)
    m = ground_model.GroundModel(cfg.ground_model)
    m.add_plane(_touchdowns(rng, 6, 0.1, 0.3, roof))
    m.add(_touchdowns(rng, 10, 0.3, 0.47, roof))
    m.add(_touchdowns(rng, 8, 0.53, 0.75, roof))
    assert len(m.facets) == 2
    assert m._shape(0, 1) == shape
    for y_lo, y_hi in ((0.15, 0.45), (0.55, 0.75), (0.46, 0.54)):
        q = np.c_[rng.uniform(-0.2, 0.2, 20), rng.uniform(y_lo, y_hi, 20)]
        err = np.abs(m.height(q) - roof(q[:, 0], q[:, 1])).max()
        assert err < 0.006, (y_lo, y_hi, err)


def test_a_step_is_two_facets_and_the_nearest_holds(cfg):
    """A 10 mm flashing step on a level roof: parallel planes do not cross, so each
    side keeps its own height (no ramp between them)."""
    rng = np.random.default_rng(3)
    roof = lambda x, y: np.where(np.asarray(y) < 0.5, 0.0, 0.010)   # noqa: E731
    m = ground_model.GroundModel(cfg.ground_model)
    m.add_plane(_touchdowns(rng, 6, 0.2, 0.45, roof, noise=0.0005))
    m.add(_touchdowns(rng, 8, 0.55, 0.75, roof, noise=0.0005))
    assert len(m.facets) == 2 and m._shape(0, 1) == 0
    assert m.height([[0.0, 0.40]])[0] == pytest.approx(0.0, abs=0.002)
    assert m.height([[0.0, 0.62]])[0] == pytest.approx(0.010, abs=0.002)


def test_a_wrong_contact_is_overwritten_by_the_next_touchdown_there(cfg):
    """A switch that closed in mid-air (25 mm above a level roof) makes a facet of its
    own; the next touch-down within replace_radius, on the real roof, removes it."""
    rng = np.random.default_rng(4)
    roof = _plane(0.0)
    m = ground_model.GroundModel(cfg.ground_model)
    m.add_plane(_touchdowns(rng, 6, -0.2, 0.2, roof))
    elsewhere = m.height([[-0.15, 0.0]])[0]
    assert abs(elsewhere) < 0.004
    m.add([[0.10, 0.30, 0.025]])
    assert m.height([[0.10, 0.31]])[0] == pytest.approx(0.025, abs=0.002)   # believed ...
    assert m.height([[-0.15, 0.0]])[0] == elsewhere        # ... but only near itself
    m.add([[0.11, 0.31, 0.0]])
    assert m.rejected == 1 and len(m.facets) == 1
    assert abs(m.height([[0.10, 0.31]])[0]) < 0.004


def test_points_far_behind_are_forgotten(cfg):
    m = ground_model.GroundModel(cfg.ground_model)
    m.add_plane([[0, 0, 0], [0.2, 0, 0], [0, 0.2, 0]])
    m.add([[0, 2.0, 0]], near=np.array([0.0, 2.0, 0.0]))
    assert len(m.pts) == 1


def _assert_fits_are_fresh_least_squares(m):
    """Every facet's incremental plane and spread equal a fresh least-squares fit
    (``GroundModel._fit``, ``_spread``) of the points it holds now."""
    assert sum(f.n for f in m.facets) == len(m.pts)
    for k, f in enumerate(m.facets):
        pts = m.pts[m.facet_of == k]
        assert f.n == len(pts) > 0
        np.testing.assert_allclose(f.coef, m._fit(pts, f.prior), rtol=1e-9, atol=1e-12)
        assert f.spread() == pytest.approx(ground_model._spread(pts), rel=1e-9, abs=1e-9)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_incremental_facet_fit_equals_a_fresh_least_squares_fit(cfg, seed):
    """Adds, replacements (a touch-down overwriting another facet's points nearby),
    forgetting (far behind, and beyond ``memory``): after each, the running sums give
    the same planes as ``lstsq`` over the facets' points (seeded, a ridge walked over
    with wrong contacts and long strides)."""
    rng = np.random.default_rng(seed)
    roof = _crease(15.0, -15.0, y_c=0.6)
    m = ground_model.GroundModel(cfg.ground_model)
    m.add_plane(_touchdowns(rng, 6, -0.2, 0.2, roof))
    _assert_fits_are_fresh_least_squares(m)
    y = 0.2
    replaced = forgotten = 0
    for _ in range(120):
        y += rng.uniform(0.0, 0.04)
        q = _touchdowns(rng, int(rng.integers(1, 4)), y - 0.05, y + 0.05, roof)
        if rng.random() < 0.1:
            q[0, 2] += rng.choice([-1.0, 1.0]) * rng.uniform(0.015, 0.04)   # a wrong contact
        n, rej = len(m.pts), m.rejected
        m.add(q, near=np.array([0.0, y, 0.0]))
        replaced += m.rejected - rej
        forgotten += n + len(q) - len(m.pts) - (m.rejected - rej)
        _assert_fits_are_fresh_least_squares(m)
    assert replaced > 0 and forgotten > 0 and len(m.pts) == cfg.ground_model.memory
    shapes = m._shapes()                # all pairs at once: as one pair at a time
    assert [[m._shape(a, b) if a != b else 0 for b in range(len(m.facets))]
            for a in range(len(m.facets))] == shapes.tolist()


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_height_query_equals_its_all_arrays_form_as_the_model_changes(cfg, seed):
    """``GroundModel.height`` (cached planes and point groups, per-query choice in plain
    floats) gives exactly the numbers of ``_height_arrays`` (the definition, all in
    arrays) after every change of the model: its cache is dropped whenever the facets
    or their points change (seeded walks over a ridge with wrong contacts)."""
    rng = np.random.default_rng(seed)
    roof = _crease(15.0, -15.0, y_c=0.6)
    m = ground_model.GroundModel(cfg.ground_model)
    m.add_plane(_touchdowns(rng, 6, -0.2, 0.2, roof))
    y, multi = 0.2, 0
    for _ in range(80):
        y += rng.uniform(0.0, 0.04)
        q = _touchdowns(rng, int(rng.integers(1, 4)), y - 0.05, y + 0.05, roof)
        if rng.random() < 0.1:
            q[0, 2] += rng.choice([-1.0, 1.0]) * rng.uniform(0.015, 0.04)   # a wrong contact
        xy = np.c_[rng.uniform(-0.3, 0.3, 6), y + rng.uniform(-0.3, 0.3, 6)]
        m.height(xy)                    # (fills the cache before the change)
        m.add(q, near=np.array([0.0, y, 0.0]))
        got = m.height(xy)
        if len(m.facets) > 1:
            multi += 1
            np.testing.assert_array_equal(got, m._height_arrays(xy))
        assert m.height(xy[:1]).shape == (1,)
    assert multi > 10
    c = m.copy()                        # a copy carries its sums
    c.add(_touchdowns(rng, 3, y, y + 0.05, roof))
    _assert_fits_are_fresh_least_squares(c)
    _assert_fits_are_fresh_least_squares(m)


def _walk(cfg, slope_deg, seconds, att_noise_deg=0.0, seed=0, drift_at=None):
    """Drive GroundFootholds.observe with the gait's own feet on an ideal roof: the body
    walks forward at 0.1 m/s along a plane of ``slope_deg``; returns (model, true
    body displacement, source)."""
    from hexapod.firmware_py import controller
    p = controller.ControllerParams(cfg)
    gp = p.gp
    gs = gait.init_gait(gp)
    src = ground_model.GroundFootholds(cfg.ground_model)
    rng = np.random.default_rng(seed)
    a = math.radians(slope_deg)
    R = np.array([[1, 0, 0], [0, math.cos(a), -math.sin(a)], [0, math.sin(a), math.cos(a)]])
    pivot = np.zeros(3)
    pos = np.zeros(3)
    dt = cfg.dt
    t = 0.0
    prev = None
    for _ in range(int(seconds / dt)):
        feet, stance = gait.step(gp, gs, 0.0, 0.1, 0.0, dt)
        if prev is not None:
            # the body moves as the feet on the ground push it (rigid, no slip)
            both = stance & prev[1]
            if both.any():
                pos = pos - R @ (feet[both] - prev[0][both]).mean(axis=0)
        prev = (feet.copy(), stance.copy())
        n = np.radians(rng.normal(0.0, att_noise_deg, 2)) if att_noise_deg else (0.0, 0.0)
        Rn = R @ np.array([[1, 0, 0], [0, math.cos(n[0]), -math.sin(n[0])],
                           [0, math.sin(n[0]), math.cos(n[0])]])
        t += dt
        if drift_at is not None and abs(t - drift_at) < dt / 2:
            src.pos[2] += 0.006             # the feet slipped: the odometry is 6 mm off
            src.anchor[:, 2] += 0.006
        src.observe(FootholdObservation(t, feet, stance, stance, stance.copy(),
                                        body_pose.NEUTRAL, pivot, Rn))
    return src, pos


def test_leg_odometry_follows_the_body_up_a_roof(cfg):
    src, pos = _walk(cfg, 18.4, 10.0)
    travelled = float(np.linalg.norm(pos))
    assert travelled > 0.8
    assert np.linalg.norm(src.pos - pos) < 0.002          # kinematics only: exact
    # every touch-down is on the one roof plane it started on
    assert len(src.model.facets) == 1
    assert math.degrees(math.atan(src.model.facets[0].coef[2])) == pytest.approx(18.4, abs=0.5)


def test_leg_odometry_drift_is_bounded_with_attitude_noise(cfg):
    """0.5 deg (1 sigma) attitude noise per tick: the drift stays below 2 % of the
    distance (the model is used within a body length of where it was felt)."""
    src, pos = _walk(cfg, 18.4, 10.0, att_noise_deg=0.5, seed=5)
    assert np.linalg.norm(src.pos - pos) < 0.02 * np.linalg.norm(pos)


def test_touchdowns_on_known_ground_pull_the_height_drift_back(cfg):
    """6 mm of vertical odometry drift (feet that slipped) on a known roof: the
    touch-downs that follow land 6 mm off the map (within facet_tol: known ground, not
    a surprise) and pull the robot back onto it; without the correction it stays."""
    moved = {}
    for gain in (0.0, cfg.ground_model.relocalize_gain):
        c = cfg.with_ground_model(relocalize_gain=gain)
        src, pos = _walk(c, 18.4, 6.0, drift_at=3.0)
        moved[gain] = abs(float(src.pos[2] - pos[2]))
    assert moved[0.0] > 0.005
    assert moved[cfg.ground_model.relocalize_gain] < 0.002   # (the facet gives a little too)


def test_a_pause_off_the_feet_starts_the_model_afresh(cfg):
    src, _ = _walk(cfg, 0.0, 1.0)
    assert not src.model.empty
    o = FootholdObservation(5.0, np.zeros((6, 3)), np.zeros(6, bool), np.zeros(6, bool),
                            np.zeros(6, bool), body_pose.NEUTRAL, np.zeros(3), np.eye(3))
    src.observe(o)
    assert src.model.empty and src.resets == 1


def test_heights_are_where_the_ground_is_expected_under_each_landing(cfg):
    """A model holding a 10 mm step ahead: the heights put the feet that land beyond it
    10 mm up, the others on the plane."""
    from hexapod.firmware_py import controller
    p = controller.ControllerParams(cfg)
    gp = p.gp
    src = ground_model.GroundFootholds(cfg.ground_model)
    nz = gp.neutral[0, 2]
    src.model.add_plane(np.c_[gp.neutral[:, :2], np.full(6, nz)])
    ahead = np.c_[np.array([[-0.2, 0.32], [0.0, 0.33], [0.2, 0.32]]), np.full(3, nz + 0.010)]
    src.model.add(ahead)
    stance = np.array([False, True, True, True, True, False])    # the front feet swing
    landing = gp.neutral.copy()
    landing[:, 1] += 0.08
    q = FootholdQuery(gp.neutral.copy(), stance, gp, body_pose.NEUTRAL, np.zeros(3), cfg.dt,
                      landing, np.eye(3))
    h = src.heights(q)
    assert h[[0, 5]] == pytest.approx([0.010, 0.010], abs=0.001)
    assert np.abs(h[1:5]).max() < 0.001


@pytest.mark.parametrize("lift, expect", [(0.0, 0.02), (0.0, -0.02)])
def test_a_swing_rises_early_and_drops_late(lift, expect):
    u = np.linspace(0.0, 1.0, 101)
    z = np.array([touchdown.swing_offset(lift, expect, x, 0.4, 0.5) for x in u])
    assert z[0] == lift and z[-1] == pytest.approx(expect)
    assert np.all(np.diff(z) * np.sign(expect - lift) >= -1e-12)       # monotonic
    if expect > lift:
        assert z[40] == pytest.approx(expect)        # up by 40 % of the swing
    else:
        assert z[50] == lift                          # down only after half of it


def test_ground_beyond_reach_is_no_edge(cfg):
    """A foot whose expected ground is beyond its reach (a valley bottom under the middle
    legs) ends its swing without a search and without the ``foothold`` stop; it is no
    support until it touches."""
    tp = cfg.touchdown
    ts = touchdown.TouchdownState()
    ts.expect[:] = 0.0
    ts.expect[1] = -(tp.reach + tp.range_margin) - 0.01
    legs = np.ones(6, bool)
    u = np.full(6, -1.0)
    u[[1, 3, 5]] = 0.999
    assert touchdown.plan(tp, ts, u, 0.01, legs, np.zeros(6, bool))
    assert ts.short[1] and not ts.searching[1] and ts.searching[3] and ts.searching[5]
    assert not touchdown.support_mask(tp, ts, np.full(6, -1.0), legs)[1]


def test_the_ground_model_needs_touchdown():
    d = config.load_yaml_dict()
    d["ground_model"] = {"enabled": True}
    d["touchdown"]["enabled"] = False
    with pytest.raises(config.ConfigError, match="ground_model.enabled"):
        config.parse_robot_config(d)


def test_the_robot_as_shipped_walks_on_the_plane():
    cfg = config.load_robot_config()
    from hexapod.firmware_py import controller, footholds
    assert not cfg.ground_model.enabled
    assert controller.init_controller(cfg).footholds is footholds.PLANE


def test_the_body_leans_toward_the_ground_ahead_only_with_margin_to_spare(cfg):
    """Levelling toward where the swinging feet will land tips the CoG over a crest; it
    is allowed only while the last stability margin exceeds ahead_margin."""
    from hexapod.firmware_py import controller, footholds
    s = controller.init_controller(cfg)
    s.margin = cfg.ground_model.ahead_margin + 0.01
    assert footholds._lean_ahead(s)
    s.margin = cfg.ground_model.ahead_margin - 0.01
    assert not footholds._lean_ahead(s)


def test_a_crease_sharper_than_the_limit_stops_the_walk(cfg):
    """The ridge of a 30 deg roof (a 60 deg change) felt by the front feet: fault
    ``crease`` (HOLD); the paper's 30 deg ridge does not trip it."""
    from hexapod.firmware_py import controller, footholds
    for a0, a1, tripped in ((15.0, -15.0, False), (30.0, -30.0, True)):
        s = controller.init_controller(cfg)
        m = s.footholds.model
        rng = np.random.default_rng(6)
        roof = _crease(a0, a1)
        m.add_plane(_touchdowns(rng, 6, 0.1, 0.3, roof))
        m.add(_touchdowns(rng, 8, 0.3, 0.47, roof))
        m.add(_touchdowns(rng, 6, 0.53, 0.7, roof))
        footholds._check_crease(s, s.footholds)
        assert ("crease" in s.sup.latched) == tripped, math.degrees(s.footholds.crease())


def test_the_walk_slows_down_while_a_crease_is_known(cfg):
    from hexapod.firmware_py import controller, footholds
    cfg = cfg.with_ground_model(crease_speed=0.7)     # (the default, 1.0, does not slow)
    s = controller.init_controller(cfg)
    rng = np.random.default_rng(7)
    roof = _crease(15.0, -15.0)                       # the paper's ridge: a 30 deg change
    s.footholds.model.add_plane(_touchdowns(rng, 6, 0.1, 0.3, roof))
    s.footholds.model.add(_touchdowns(rng, 6, 0.3, 0.47, roof))
    assert footholds._crease_speed(s, s.footholds) == 1.0
    s.footholds.model.add(_touchdowns(rng, 8, 0.53, 0.7, roof))
    assert footholds._crease_speed(s, s.footholds) == 0.7


def test_an_expecting_source_never_adds_its_heights_to_the_feet(cfg):
    """Sitting down (``footholds.gait_step`` without touch-down's placement) with the
    ground model on: the gait's feet as they are -- the model's heights are where swings
    fly, not offsets (added, they moved the feet of a robot that was sitting down)."""
    from hexapod.firmware_py import controller, footholds, gait
    s = controller.init_controller(cfg)
    gp = s.gp
    s.footholds.model.add_plane(np.c_[gp.neutral[:, :2], np.full(6, gp.neutral[0, 2])])
    s.footholds.model.add(np.c_[[[-0.2, 0.32], [0.2, 0.33]], [gp.neutral[0, 2] + 0.02] * 2])
    ref = gait.init_gait(gp)
    want, _ = gait.step(gp, ref, 0.0, 0.1, 0.0, cfg.dt)
    got, _ = footholds.gait_step(s, 0.0, 0.1, 0.0, cfg.dt)
    assert np.array_equal(got, want) and s.source_dz is None
