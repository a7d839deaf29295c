"""Touch-down detection (firmware_py/touchdown.py): feet find lower and higher ground,
the gait pauses while a foot probes, no ground stops the walk with the other feet down,
the body leans away from an unfelt foothold, levelling removes the footholds' plane."""
import dataclasses

import numpy as np
import pytest

from hexapod.firmware_py.config import load_robot_config
from hexapod.firmware_py import controller as ctl
from hexapod.firmware_py import gait, touchdown
from hexapod.firmware_py.commands import Command
from hexapod.hal.types import ImuSample

DT = 0.01
MM = 1e-3


def _readback(s):
    """The joints read back as the loop reads them: while disarmed / calibrating only
    (a constant pose on the feet would be a leg ignoring its targets: "tracking")."""
    return s.params.q_stand.copy() if s.mode in ("disarmed", "calibrating") else None


@pytest.fixture(scope="module")
def gp(robot):
    return gait.GaitParams.from_config(robot.with_arm(swing="bezier"), kind="tripod")


def params(**kw):
    base = dict(enabled=True, level_rate=0.0)     # a rigid body: no levelling unless asked
    base.update(kw)
    return dataclasses.replace(load_robot_config().touchdown, **base)


class World:
    """The gait + touch-down on a body that does not move: foot i touches when it is
    commanded at or below its ground, ``ground[i]`` m from the nominal stance plane."""

    def __init__(self, gp, tp, ground, vy=0.1):
        self.gp, self.tp = gp, tp
        self.ground = np.array(ground, float)
        self.gs = gait.init_gait(gp)
        self.ts = touchdown.TouchdownState()
        self.vy = vy
        self.legs = np.ones(6, bool)
        self.contacts = np.ones(6, bool)
        self.out = gp.neutral.copy()
        self.log = []

    def tick(self):
        gp, ts = self.gp, self.ts
        u = gait.swing_progress(gp, self.gs)
        hold = touchdown.plan(self.tp, ts, u, DT / gp.t_swing, self.legs, self.contacts)
        phase = self.gs.phase
        feet, _ = gait.step(gp, self.gs, 0.0, self.vy, 0.0, 0.0 if hold else DT)
        u = gait.swing_progress(gp, self.gs)
        self.out, support = touchdown.update(self.tp, ts, feet, u, gp.neutral[:, 2],
                                             gp.neutral[:, :2], self.legs, self.contacts, DT)
        nz = gp.neutral[:, 2]
        self.contacts = self.out[:, 2] <= nz + self.ground + 1e-4
        self.log.append(dict(hold=hold, phase=phase, support=support.copy(),
                             dz=ts.dz.copy(), u=u.copy(), z=self.out[:, 2].copy()))
        return self.log[-1]

    def run(self, ticks):
        for _ in range(ticks):
            self.tick()
        return self


def test_disabled_is_the_plain_gait(gp):
    tp = params(enabled=False)
    ts = touchdown.TouchdownState()
    gs = gait.init_gait(gp)
    for _ in range(200):
        feet, stance = gait.step(gp, gs, 0.0, 0.1, 0.0, DT)
        u = gait.swing_progress(gp, gs)
        assert not touchdown.plan(tp, ts, u, 0.1, np.ones(6, bool), np.zeros(6, bool))
        out, support = touchdown.update(tp, ts, feet, u, gp.neutral[:, 2], gp.neutral[:, :2],
                                        np.ones(6, bool), np.zeros(6, bool), DT)
        assert np.array_equal(out, feet) and np.array_equal(support, stance)


def test_swing_progress_matches_the_gait_phase(gp):
    gs = gait.init_gait(gp)
    seen = []
    for _ in range(120):
        gait.step(gp, gs, 0.0, 0.1, 0.0, DT)
        u = gait.swing_progress(gp, gs)
        assert np.all((u == -1.0) == ~gs.swing)
        assert np.all(u[gs.swing] >= 0.0) and np.all(u[gs.swing] <= 1.0)
        seen.append(u[0])
    swing0 = [v for v in seen if v >= 0]
    assert np.all(np.diff(swing0[:30]) > 0)          # increases through a swing


def test_on_flat_ground_every_foot_lands_and_the_gait_hardly_pauses(gp):
    w = World(gp, params(), np.zeros(6)).run(400)
    holds = sum(r["hold"] for r in w.log)
    assert holds < 0.1 * len(w.log)                  # a tick or two at each touch-down
    assert not w.ts.missing.any()
    assert np.abs(w.ts.dz).max() < 3 * MM
    assert all(r["support"].sum() >= 3 for r in w.log)


def test_lower_ground_is_searched_with_the_gait_paused_and_found(gp):
    ground = np.zeros(6)
    ground[0] = -20 * MM                              # RF steps down 20 mm
    w = World(gp, params(), ground).run(300)
    runs, k = [], 0                                   # the pauses, as (start, length)
    while k < len(w.log):
        if w.log[k]["hold"]:
            j = k
            while j < len(w.log) and w.log[j]["hold"]:
                j += 1
            runs.append((k, j - k))
            k = j
        k += 1
    start, n = max(runs, key=lambda r: r[1])
    assert n >= 10                                    # 20 mm at 0.1 m/s: about 0.2 s
    # while it probes, the gait does not move and the other tripod stays down
    for r in w.log[start:start + n - 1]:              # (the last one: it has landed)
        assert r["phase"] == w.log[start]["phase"]
        assert r["support"][[5, 1, 3]].all() and not r["support"][0]
    assert w.ts.dz[0] == pytest.approx(-20 * MM, abs=1.5 * MM)
    assert not w.ts.missing.any()
    assert np.abs(w.ts.dz[1:]).max() < 3 * MM


def test_higher_ground_is_found_before_the_swing_ends(gp):
    ground = np.zeros(6)
    ground[0] = 15 * MM
    w = World(gp, params(), ground)
    for _ in range(80):
        r = w.tick()
        if w.ts.landed[0] and r["u"][0] >= 0:
            break
    assert w.ts.landed[0] and 0.5 <= r["u"][0] < 1.0        # landed mid-descent
    assert w.ts.dz[0] == pytest.approx(15 * MM, abs=1.5 * MM)
    z = r["z"][0]
    w.run(20)                                        # keeps that height, no dig-in
    assert w.ts.dz[0] == pytest.approx(15 * MM, abs=1.5 * MM)
    assert min(x["z"][0] for x in w.log[-20:]) >= z - 1e-9


def test_no_ground_stops_the_walk_with_every_other_foot_down(gp):
    tp = params()
    ground = np.zeros(6)
    ground[0] = -1.0                                  # over the edge
    w = World(gp, tp, ground).run(400)
    assert w.ts.missing[0] and w.log[-1]["hold"]
    tail = w.log[-50:]
    assert all(r["hold"] for r in tail)
    assert len({r["phase"] for r in tail}) == 1       # frozen
    assert all(not r["support"][0] and r["support"][1:].all() for r in tail)
    # the foot went below its reach only by lowering the body (the others rose; this
    # body does not really move, so they lose contact and follow the ground back down)
    assert w.ts.dz[0] == pytest.approx(-tp.reach)
    assert np.all(w.ts.dz[1:] > 0) and np.all(w.ts.dz[1:] <= tp.max_rise)
    assert w.ts.dz[1:].mean() - w.ts.dz[0] >= tp.max_depth - 1 * MM
    # ... and leans away from it: the feet move toward RF in the body frame
    away = w.ts.shift @ gp.neutral[0, :2] / np.linalg.norm(gp.neutral[0, :2])
    assert away == pytest.approx(tp.retreat, rel=1e-6)


class LimitedWorld(World):
    """``World`` where foot 0's leg cannot go below ``floor`` (the controller's IK says no)
    and ``touch_at`` (tick) closes its contact whatever its height (the body settling)."""

    def __init__(self, gp, tp, ground, floor, touch_at=None):
        super().__init__(gp, tp, ground)
        self.floor, self.touch_at, self.k = floor, touch_at, 0

    def tick(self):
        gp, ts = self.gp, self.ts
        u = gait.swing_progress(gp, self.gs)
        hold = touchdown.plan(self.tp, ts, u, DT / gp.t_swing, self.legs, self.contacts)
        feet, _ = gait.step(gp, self.gs, 0.0, self.vy, 0.0, 0.0 if hold else DT)
        u = gait.swing_progress(gp, self.gs)
        nz = gp.neutral[:, 2]
        self.out, support = touchdown.update(
            self.tp, ts, feet, u, nz, gp.neutral[:, :2], self.legs, self.contacts, DT,
            reach_ok=lambda i, f: i != 0 or f[2] >= nz[0] + self.floor - 1e-12)
        self.contacts = self.out[:, 2] <= nz + self.ground + 1e-4
        self.k += 1
        if self.touch_at is not None and self.k >= self.touch_at:
            self.contacts[0] = True
        self.log.append(dict(hold=hold, searching=ts.searching[0], missing=ts.missing[0],
                             dz=ts.dz.copy()))
        return self.log[-1]


def _limit_ticks(log):
    """Ticks foot 0 searched at the end of its travel (dz no longer changing)."""
    at = [k for k in range(1, len(log)) if log[k]["searching"]
          and log[k]["dz"][0] == log[k - 1]["dz"][0]]
    return at


def test_a_foot_out_of_travel_waits_for_contact_before_it_is_missing(gp):
    """No leg travel left (the IK refuses lower, the body at its own limit): the foot
    waits ``limit_wait`` with the gait paused, then it is missing (``foothold``)."""
    tp = params(max_rise=0.5 * MM, limit_wait=0.2)
    ground = np.zeros(6)
    ground[0] = -1.0                                   # no ground
    w = LimitedWorld(gp, tp, ground, floor=-10 * MM).run(400)
    assert w.ts.missing[0]
    waited = _limit_ticks(w.log)
    assert len(waited) == pytest.approx(tp.limit_wait / DT, abs=1.5)
    assert all(w.log[k]["hold"] for k in waited)       # the gait paused meanwhile
    assert w.ts.dz[0] == pytest.approx(-10 * MM, abs=3 * MM)   # (the floor is of the swing end)


def test_a_contact_while_a_foot_waits_at_its_limit_is_a_touch_down(gp):
    tp = params(max_rise=0.5 * MM, limit_wait=0.2)
    ground = np.zeros(6)
    ground[0] = -1.0
    probe = LimitedWorld(gp, tp, ground, floor=-10 * MM).run(400)
    first = _limit_ticks(probe.log)[0]                 # the tick its travel ran out
    w = LimitedWorld(gp, tp, ground, floor=-10 * MM, touch_at=first + 10).run(400)
    assert not w.ts.missing.any()                      # landed at the limit: no stop
    assert w.ts.dz[0] == pytest.approx(-10 * MM, abs=3 * MM)   # (the floor is of the swing end)
    assert not w.log[-1]["hold"]


def test_on_missing_continue_walks_on(gp):
    ground = np.zeros(6)
    ground[0] = -1.0
    w = World(gp, params(stop_on_missing=False), ground)
    missing_seen = False
    for _ in range(400):
        w.tick()
        missing_seen |= bool(w.ts.missing[0])
    assert missing_seen
    assert len({r["phase"] for r in w.log[-150:]}) > 50     # the gait keeps going


def test_levelling_removes_the_plane_and_keeps_the_rest(gp):
    tp = params(level_rate=0.05)
    ts = touchdown.TouchdownState()
    xy = gp.neutral[:, :2]
    plane = 0.005 + 0.03 * xy[:, 0] - 0.05 * xy[:, 1]     # inside the reach / rise limits
    bump = np.array([0.0, 0.006, 0.0, 0.0, -0.006, 0.0])   # middle legs: not a plane
    A = np.c_[np.ones(6), xy]
    bump -= A @ np.linalg.lstsq(A, bump, rcond=None)[0]     # its own plane removed
    ts.dz[:] = plane + bump
    ts.landed[:] = True
    feet = gp.neutral.copy()
    u = np.full(6, -1.0)
    worst = []
    for _ in range(200):
        out, _ = touchdown.update(tp, ts, feet, u, gp.neutral[:, 2], xy, np.ones(6, bool),
                                  np.ones(6, bool), DT)
        worst.append(np.abs(ts.dz - bump).max())
    assert worst[0] > 0.005 and worst[-1] < 1e-6
    assert np.allclose(ts.dz, bump, atol=1e-6)
    # rate limited: no foot moved more than level_rate * dt in one tick
    assert np.all(np.abs(np.diff(worst)) <= 0.05 * DT + 1e-12)


def _walking_driver(robot, contacts_fn, ticks):
    cfg = robot.with_touchdown(enabled=True)
    s = ctl.init_controller(cfg)
    t = 0.0
    recs = []
    imu = ImuSample(t=0.0, accel=np.array([0.0, 0.0, 9.80665]), gyro=np.zeros(3))
    for k in range(ticks):
        t += cfg.dt
        cmd = Command(mode="arm", t=t) if k == 0 else Command(vy=0.1, t=t, ttl=0.5)
        smp = ctl.Sample(t=t, imu=dataclasses.replace(imu, t=t), voltage=8.0,
                         joints=_readback(s), contacts=contacts_fn(s))
        rec = ctl.step(s, smp, cmd, cfg.dt)
        q = rec.targets
        assert np.all(np.isfinite(q))
        recs.append(rec)
    return s, recs


def test_controller_stops_when_the_feet_find_no_ground(robot):
    """Contacts that never close (a robot lifted off the ground, or a dead sensor
    reading False): the first tripod to land searches, finds nothing, the walk stops
    (fault foothold, HOLD) with the gait frozen and torque on -- no sit, no drop."""
    s, recs = _walking_driver(robot, lambda s: np.zeros(6, bool), 900)
    walking = [r for r in recs if r.state == "walking"]
    assert walking, [r.state for r in recs][::50]
    last = recs[-1]
    assert "foothold" in last.faults and last.action == "hold" and last.torque
    assert len({r.phase for r in recs[-100:]}) == 1
    assert s.td.missing.any()


def test_controller_stops_walking_when_the_contact_reads_fail(robot):
    """Sensors that stop answering: fault contacts (HOLD) after touchdown.fault_ticks
    failed reads; the robot stops on its feet, torque on, nothing learned meanwhile."""
    s, recs = _walking_driver(robot, lambda s: None, 600)
    assert recs[-1].state in ("ready", "walking") and recs[-1].torque
    assert "contacts" in recs[-1].faults and recs[-1].action == "hold"
    assert len({r.phase for r in recs[-100:]}) == 1      # stopped (a probe may be frozen)
    assert not s.td.dz.any()


def test_a_search_waiting_on_failed_reads_ends_and_sitting_finishes(robot):
    """Found by review: a foot searching when the reads stopped kept the gait paused
    for ever, and a sit request never finished. Now the search ends (max_search_time)
    and sitting stops probing and sits down."""
    box = {"k": 0}

    def contacts(s):
        box["k"] += 1
        if s.td.searching.any() or box["k"] > 10 ** 6:
            box["k"] = 10 ** 6 + 1                    # from the first search on: no reads
            return None
        return np.zeros(6, bool) if s.mode == "walking" else np.ones(6, bool)
    cfg = robot.with_touchdown(enabled=True)
    s = ctl.init_controller(cfg)
    t, states = 0.0, []
    imu = ImuSample(t=0.0, accel=np.array([0.0, 0.0, 9.80665]), gyro=np.zeros(3))
    for k in range(3000):
        t += cfg.dt
        if k == 0:
            cmd = Command(mode="arm", t=t)
        elif k == 1500:
            cmd = Command(mode="sit", t=t)
        else:
            cmd = Command(vy=0.1, t=t, ttl=0.5) if k < 1500 else None
        smp = ctl.Sample(t=t, imu=dataclasses.replace(imu, t=t), voltage=8.0,
                         joints=_readback(s), contacts=contacts(s))
        rec = ctl.step(s, smp, cmd, cfg.dt)
        states.append(rec.state)
    assert "walking" in states and states[-1] == "disarmed"


def _max_foot_step(log):
    z = np.array([r["out"] for r in log])
    return float(np.abs(np.diff(z, axis=0)).max())


class JumpWorld(World):
    """World that also keeps the full foot targets, and can drop contact reads."""

    def __init__(self, *a, drop=None, **k):
        super().__init__(*a, **k)
        self.drop = drop

    def tick(self):
        if self.drop is not None and self.drop(len(self.log)):
            keep = self.contacts
            self.contacts = None
            r = super().tick()
            if self.contacts is None:
                self.contacts = keep
        else:
            r = super().tick()
        r["out"] = self.out.copy()
        return r


def test_foot_targets_never_jump_while_probing_leaning_or_on_failed_reads(gp):
    """Found by review: the lean-away moved the probing foot itself out of its reach, and
    a failed read dropped an early-landed foot back onto its swing curve (9-16 mm jumps).
    Every foot target now moves at most a normal gait step per tick."""
    plain = World(gp, params(), np.zeros(6))
    for _ in range(400):
        plain.tick()
        plain.log[-1]["out"] = plain.out.copy()
    limit = _max_foot_step(plain.log) + 1.5 * MM    # + search / lean speeds (1 mm/tick)
    ground = np.zeros(6)
    ground[[0, 4]] = [-1.0, 12 * MM]                  # no ground under RF, higher under LM
    rng = np.random.default_rng(0)
    w = JumpWorld(gp, params(level_rate=0.05), ground, drop=lambda k: rng.random() < 0.2)
    w.run(500)
    assert w.ts.missing[0] and np.hypot(*w.ts.shift) > 0.02      # it did lean away
    assert _max_foot_step(w.log) <= limit, (_max_foot_step(w.log), limit)
    assert np.allclose(w.log[-1]["out"][0, :2], w.log[-60]["out"][0, :2])  # RF stays put


def test_a_stuck_closed_switch_is_a_fault_not_a_ratchet(gp):
    """Found by review: a switch reading 'contact' all the time made every swing 'land'
    at its height at mid-descent, ratcheting the feet up to max_rise."""
    tp = params()
    w = World(gp, tp, np.full(6, 1.0))               # the ground is 'everywhere above'
    w.run(400)
    assert w.ts.stuck.any()
    assert np.abs(w.ts.dz).max() < 3 * MM


class EdgeWorld(World):
    """``World`` where foot 0's contact reads open in stance from tick ``open_from`` (of
    its stance) for ``open_for`` ticks: a foot on the roof's very edge line (closed at the
    touch-down, off it as it takes the load) or, short, one that settles."""

    def __init__(self, gp, tp, open_from=2, open_for=1000, stance=1):
        super().__init__(gp, tp, np.zeros(6))
        self.open_from, self.open_for, self.stance, self.k, self.n = \
            open_from, open_for, stance, 0, 0

    def tick(self):
        u_before = gait.swing_progress(self.gp, self.gs)[0]
        r = super().tick()
        if r["u"][0] < 0.0:
            if u_before >= 0.0:
                self.n += 1                           # foot 0's n-th stance begins
                self.k = 0
            self.k += 1
            if self.n == self.stance and self.open_from <= self.k < self.open_from + self.open_for:
                self.contacts[0] = False
        return r


def test_a_foot_that_loses_its_contact_as_it_takes_the_load_is_lost(gp):
    """The eave's edge line (docs/results.md "The eave with the ground model"): a foot
    whose contact closed at the touch-down and reads open ``hold_open`` s (in all) in the
    first ``hold_check`` s of its stance has no ground. It is missing (lost), the gait
    freezes, the feet in the air go back down at ``back_speed`` and land, and the robot
    stands on the other five, leaning away from it."""
    tp = params()
    w = EdgeWorld(gp, tp).run(400)
    ts = w.ts
    assert ts.missing[0] and ts.lost[0]
    lost_at = next(i for i, r in enumerate(w.log) if not r["support"][0] and r["u"][0] < 0.0)
    began = max(i for i in range(1, lost_at + 1)
                if w.log[i]["u"][0] < 0.0 <= w.log[i - 1]["u"][0])
    assert (lost_at - began) * DT == pytest.approx(tp.hold_open, abs=3 * DT)
    assert w.log[lost_at]["hold"] or w.log[lost_at + 1]["hold"]
    tail = w.log[-50:]
    assert all(r["hold"] for r in tail) and len({r["phase"] for r in tail}) == 1
    assert all(not r["support"][0] and r["support"][1:].all() for r in tail)
    # the feet that were in the air when it was lost went straight down again, fast,
    # to the ground (this world's ground: the stance plane everywhere)
    air = ~w.log[lost_at]["support"] & (w.log[lost_at]["u"] >= 0.0)
    air[0] = False
    assert air.any()
    z0 = w.log[lost_at]["z"][air] - gp.neutral[air, 2]
    down = next(i for i in range(lost_at, len(w.log)) if w.log[i]["support"][air].all())
    assert (down - lost_at) * DT <= z0.max() / tp.back_speed + 3 * DT
    assert np.abs(ts.dz[1:]).max() < 3 * MM
    away = ts.shift @ gp.neutral[0, :2] / np.linalg.norm(gp.neutral[0, :2])
    assert away == pytest.approx(tp.retreat, rel=1e-6)
    # an edge that flickers is no foothold: a contact now does not bring it back
    w.contacts[0] = True
    touchdown.update(tp, ts, gp.neutral.copy(), np.full(6, -1.0), gp.neutral[:, 2],
                     gp.neutral[:, :2], w.legs, np.ones(6, bool), DT)
    assert ts.missing[0]
    touchdown.clear_missing(ts)                       # the operator's reset
    assert not ts.missing.any() and not ts.lost.any()


@pytest.mark.parametrize("open_from, open_for", [
    (2, 8),                    # a short open read as the foot loads: it settles
    (25, 1000),                # open only after the check window: unloading, not lost
])
def test_a_foot_that_holds_its_load_is_not_lost(gp, open_from, open_for):
    """Open for less than ``hold_open`` early in the stance, or open only after
    ``hold_check`` (a foot unloads when the body leans): no stop, it stays support."""
    tp = params()
    assert open_for * DT < tp.hold_open or open_from * DT > tp.hold_check
    w = EdgeWorld(gp, tp, open_from=open_from, open_for=open_for).run(300)
    assert not w.ts.missing.any() and not w.ts.lost.any()
    assert not any(r["hold"] and not r["support"][0] and r["u"][0] < 0 for r in w.log)


def test_the_hold_check_off_and_walking_on_keep_the_foot(gp):
    """``hold_check_s: 0`` turns the check off; ``on_missing: continue`` has no edge stop
    at all."""
    for tp in (params(hold_check=0.0), params(stop_on_missing=False)):
        w = EdgeWorld(gp, tp).run(300)
        assert not w.ts.missing.any()


def _hold_check_run(tp, gp, reads, up):
    """Foot 0 just began its stance; ``reads[k]`` its contact at tick k; the feet ``up``
    in the air (not landed), the others in stance. Returns the state after."""
    ts = touchdown.TouchdownState()
    ts.landed[:] = True
    ts.stance_t[:] = 0.0
    u = np.full(6, -1.0)
    for j in up:
        u[j], ts.landed[j], ts.was_swing[j] = 0.3, False, True
    for c0 in reads:
        c = np.ones(6, bool)
        c[list(up)] = False
        c[0] = c0
        touchdown.update(tp, ts, gp.neutral.copy(), u, gp.neutral[:, 2], gp.neutral[:, :2],
                         np.ones(6, bool), c, DT)
    return ts


def test_the_hold_check_counts_open_reads_in_all_while_the_robot_relies_on_the_foot(gp):
    """The check adds up the open reads (a contact that closes for a tick on the edge
    line does not restart it) and counts only while the robot relies on the foot --
    three or fewer feet on the ground, a tripod's other set in the air. With every foot
    down (standing, the end of a walk) six feet share the weight and an FSR reads open;
    in a ripple (two feet up) losing one foot leaves three: neither counts."""
    tp = params()
    n = int(round(tp.hold_check / DT))
    k = int(np.ceil(tp.hold_open / DT - 1e-9))
    flicker = [i % 6 == 5 for i in range(n)]           # closed one tick in six
    assert sum(not c for c in flicker) >= k
    tripod = (1, 3, 5)
    assert _hold_check_run(tp, gp, flicker, tripod).lost[0]
    assert not _hold_check_run(tp, gp, flicker, ()).missing.any()
    assert not _hold_check_run(tp, gp, flicker, (1, 4)).missing.any()
    short = [False] * (k - 1) + [True] * 40             # one tick short of hold_open
    assert not _hold_check_run(tp, gp, short, tripod).missing.any()


def test_a_hold_check_that_can_never_trip_is_a_config_error():
    """``hold_open_s`` longer than ``hold_check_s`` would turn the check off silently:
    refused, naming the field; ``hold_check_s: 0`` (off) is accepted."""
    from hexapod.firmware_py import config
    d = config.load_yaml_dict()
    d["touchdown"].update(hold_check_s=0.2, hold_open_s=0.25)
    with pytest.raises(config.ConfigError, match="touchdown.hold_open_s"):
        config.parse_robot_config(d)
    d["touchdown"]["hold_check_s"] = 0.0
    assert config.parse_robot_config(d).touchdown.hold_check == 0.0


def test_controller_names_a_foot_lost_as_it_took_the_load(robot):
    """The fault names the lost foot and why (an edge that held a moment)."""
    def contacts(s):
        u = gait.swing_progress(s.gp, s.gs)
        c = np.ones(6, bool)
        began = s.td.stance_t[0] < 1.0
        c[0] = not (u[0] < 0.0 and began and s.td.stance_t[0] > 0.02)
        return c
    s, recs = _walking_driver(robot, contacts, 700)
    faults = [r for r in recs if "foothold" in r.faults]
    assert faults and faults[-1].action == "hold" and s.td.lost[0]
    assert "foot 0 lost its ground" in s.sup.latched["foothold"]


def test_a_missing_stance_foot_that_touches_again_is_back(gp):
    """Found by review: 'missing' never cleared, so a robot lifted and set down again
    stayed faulted. A stance foot that reads contact again is back; one that does not
    stays missing, and its missing-ness is never invented in stance (an unloaded stance
    foot is not lowered: when the body tips that would push it over further)."""
    tp = params()
    ts = touchdown.TouchdownState()
    ts.landed[:] = True
    ts.missing[2] = True                              # RR found nothing at its touch-down
    feet, u, legs = gp.neutral.copy(), np.full(6, -1.0), np.ones(6, bool)
    nz, xy = gp.neutral[:, 2], gp.neutral[:, :2]
    c = np.ones(6, bool)
    c[[2, 5]] = False                                 # RR still nothing, LF unloaded
    for _ in range(100):
        _, support = touchdown.update(tp, ts, feet, u, nz, xy, legs, c, DT)
    assert ts.missing[2] and not ts.missing[5] and ts.dz[5] == 0.0
    assert not support[2] and support[5]
    _, support = touchdown.update(tp, ts, feet, u, nz, xy, legs, np.ones(6, bool), DT)
    assert not ts.missing.any() and support.all()


def test_the_support_mask_does_not_depend_on_a_failed_read(gp):
    for stop in (True, False):
        tp = params(stop_on_missing=stop)
        ts = touchdown.TouchdownState()
        ts.missing[3] = ts.landed[1] = True
        u = np.array([-1.0, 0.7, -1.0, -1.0, 0.3, -1.0])
        ts.was_swing[:] = u >= 0                          # mid-swing, not a new lift-off
        args = (gp.neutral.copy(), u, gp.neutral[:, 2], gp.neutral[:, :2], np.ones(6, bool))
        a = touchdown.support_mask(tp, ts, u, np.ones(6, bool))
        _, b = touchdown.update(tp, ts.copy(), *args, None, DT)
        assert np.array_equal(a, b)
        assert a[1] and not a[4] and a[3] == (not stop)


def test_five_leg_switch_drops_the_failed_legs_offsets(robot):
    """Found by review: the parked foot kept its old height offset (24 mm low)."""
    from hexapod.firmware_py import kinematics
    cfg = robot.with_touchdown(enabled=True)
    s = ctl.init_controller(cfg)
    imu = ImuSample(t=0.0, accel=np.array([0.0, 0.0, 9.80665]), gyro=np.zeros(3))
    t = 0.0
    for k in range(1200):
        t += cfg.dt
        cmd = None
        if k == 0:
            cmd = Command(mode="arm", t=t)
        elif s.mode == "ready" and s.gp.failed_leg < 0 and not s.td.dz.any():
            s.td.dz[:] = [-0.02, 0.01, 0.0, 0.0, 0.0, 0.01]   # as if found on a crease
            cmd = Command(mode="fail_leg", leg=0, t=t)
        smp = ctl.Sample(t=t, imu=dataclasses.replace(imu, t=t), voltage=8.0,
                         joints=_readback(s), contacts=np.ones(6, bool))
        rec = ctl.step(s, smp, cmd, cfg.dt)
        q = rec.targets
    assert s.gp.failed_leg == 0 and s.mode == "ready"
    foot = kinematics.legs_fk(cfg, q)[0]
    assert np.allclose(foot, s.gp.park, atol=2e-3), (foot, s.gp.park)


def test_a_failed_read_at_the_end_of_a_swing_does_not_skip_the_probe(gp):
    """Found by review: with the read failing on the tick a swing ended, the foot went
    into stance unprobed, counted as support over a hole, for a whole cycle."""
    ground = np.zeros(6)
    ground[0] = -1.0
    w = World(gp, params(), ground)
    dropped = False
    for _ in range(400):
        u0 = gait.swing_progress(gp, w.gs)[0]
        du = DT / gp.t_swing
        if not dropped and 0.0 <= u0 and u0 + du >= 1.0 - 1e-9:
            dropped = True
            keep, w.contacts = w.contacts, None       # the read fails exactly then
            w.tick()
            w.contacts = keep if w.contacts is None else w.contacts
        else:
            w.tick()
        if w.ts.missing[0]:
            break
    assert dropped and w.ts.missing[0]
    assert not any(r["support"][0] for r in w.log[30:])     # never counted over the hole
    assert len(w.log) < 1.5 * gp.period / DT                 # found at the first touch-down


def test_sitting_down_mid_walk_still_lifts_the_feet(robot):
    """Found by review: sitting skipped the per-foot cycle bookkeeping, so a foot that
    lifted off during the finishing steps was held on the ground and dragged."""
    from hexapod.firmware_py import kinematics
    cfg = robot.with_touchdown(enabled=True)
    s = ctl.init_controller(cfg)
    imu = ImuSample(t=0.0, accel=np.array([0.0, 0.0, 9.80665]), gyro=np.zeros(3))
    t, lift = 0.0, np.zeros(6)
    z0 = None
    feet = None
    states = []
    swinging = np.zeros(6, bool)                      # swung by the gait while sitting
    for k in range(1400):
        t += cfg.dt
        cmd = (Command(mode="arm", t=t) if k == 0 else
               Command(mode="sit", t=t) if k == 700 else
               Command(vy=0.1, t=t, ttl=0.5) if k < 700 else None)
        # a foot touches when it is commanded at (or below) the flat ground
        touch = np.ones(6, bool) if z0 is None else feet[:, 2] <= z0 + 1e-3
        smp = ctl.Sample(t=t, imu=dataclasses.replace(imu, t=t), voltage=8.0,
                         joints=_readback(s), contacts=touch)
        rec = ctl.step(s, smp, cmd, cfg.dt)
        q = rec.targets
        states.append(rec.state)
        feet = kinematics.legs_fk(cfg, q)
        if rec.state == "ready" and z0 is None:
            z0 = feet[:, 2].copy()
        if k > 700 and rec.state == "sitting" and s.gs.active:
            lift = np.maximum(lift, feet[:, 2] - z0)
            swinging |= s.gs.swing
    assert s.mode == "disarmed" and states[699] == "walking", states[699]
    assert not set(rec.faults) - {"command_timeout"}, rec.faults
    assert swinging.any()
    assert np.all(lift[swinging] > 0.015), (lift, swinging)       # real lifts, not drags
