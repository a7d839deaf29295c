"""Controller tick: state machine, stand-up ramp without jumps, command expiry, faults,
five-leg switch, determinism."""
import dataclasses
import math

import numpy as np
import pytest

from hexapod.firmware_py import controller as ctl
from hexapod.firmware_py.commands import Command
from hexapod.hal.types import ImuSample

G = 9.80665
LEVEL = ImuSample(t=0.0, accel=np.array([0.0, 0.0, G]), gyro=np.zeros(3))


class Driver:
    def __init__(self, cfg, joints=None, **kw):
        self.s = ctl.init_controller(cfg, **kw)
        self.dt = cfg.dt
        self.t = 0.0
        # the servos report where the legs are (default: sat down), as the real bus does
        self.joints = self.s.params.q_sit.copy() if joints is None else joints
        self.recs = []
        self.targets = []

    def tick(self, cmd=None, imu=LEVEL, n=1, bus_ok=True):
        for _ in range(n):
            self.t += self.dt
            if imu is not None and imu.t != self.t:      # a fresh sample every tick
                imu = dataclasses.replace(imu, t=self.t)
            if cmd is not None and cmd.mode is None and cmd.ttl is not None and cmd.ttl > 1.0:
                cmd = dataclasses.replace(cmd, t=self.t)  # a live source keeps re-sending
            # as the loop does: a read-back while disarmed / calibrating only (on the feet
            # a stale sitting pose would be a leg ignoring its targets: fault "tracking")
            joints = self.joints if self.s.mode in ("disarmed", "calibrating") else None
            smp = ctl.Sample(t=self.t, imu=imu, bus_ok=bus_ok, joints=joints, voltage=8.0)
            rec = ctl.step(self.s, smp, cmd, self.dt)
            q = rec.targets
            assert q.shape == (6, 3) and np.all(np.isfinite(q))
            self.recs.append(rec)
            self.targets.append(q.copy())
            cmd = None if cmd is not None and cmd.mode is not None else cmd
        return self.recs[-1]

    def until(self, state, cmd=None, limit=2000):
        for _ in range(limit):
            rec = self.tick(cmd)
            cmd = None if cmd is not None and cmd.mode is not None else cmd
            if rec.state == state:
                return rec
        raise AssertionError("never reached %s (at %s, faults %s)"
                             % (state, self.recs[-1].state, self.recs[-1].faults))


def test_full_state_machine(robot):
    d = Driver(robot)
    rec = d.tick()
    assert rec.state == "disarmed" and not rec.torque
    assert d.tick(Command(mode="arm", t=d.t)).state == "calibrating"
    d.until("standing_up")
    assert d.recs[-2].calibrated or d.recs[-1].calibrated
    d.until("ready")
    walk = Command(vy=0.1, t=d.t, ttl=100.0)
    d.tick(walk)
    assert d.recs[-1].state == "walking"
    d.tick(walk, n=200)
    assert d.recs[-1].state == "walking" and d.recs[-1].twist[1] > 0.05
    d.until("ready", Command(t=d.t))
    assert d.s.gs.active is False
    d.tick(Command(mode="sit", t=d.t))
    assert d.recs[-1].state == "sitting"
    d.until("disarmed")
    assert not d.recs[-1].torque
    assert np.allclose(d.targets[-1], d.s.params.q_sit, atol=1e-9)
    seq = [r.state for r in d.recs]
    order = [x for i, x in enumerate(seq) if i == 0 or seq[i - 1] != x]
    assert order == ["disarmed", "calibrating", "standing_up", "ready", "walking", "ready",
                     "sitting", "disarmed"]


def test_stand_up_ramps_from_the_read_back_pose_without_a_jump(robot):
    sit = np.tile([0.0, math.radians(-40), math.radians(30)], (6, 1))
    d = Driver(robot, joints=sit)
    d.tick(Command(mode="arm", t=d.t))
    d.until("standing_up")
    k0 = len(d.targets) - 1
    d.joints = None
    d.until("ready")
    q = np.array(d.targets[k0 - 1:])
    assert np.allclose(q[0], sit)                      # starts where the legs are
    step = np.abs(np.diff(q, axis=0)).max()
    assert step <= robot.loop.stand_joint_speed * robot.dt * 1.0001
    assert np.allclose(d.targets[k0 + len(q) - 2], d.s.params.q_stand, atol=1e-9)


def test_walk_command_expires(robot):
    d = Driver(robot)
    d.tick(Command(mode="arm", t=d.t))
    d.until("ready")
    d.tick(Command(vy=0.1, t=d.t, ttl=0.5))
    d.tick(None, n=30)
    assert d.recs[-1].state == "walking"
    d.until("ready", None, limit=400)                 # nobody re-sent: it stops by itself
    expired = [r for r in d.recs if "command_timeout" in r.faults]
    assert expired and d.s.gs.active is False


def test_disarm_is_immediate_and_arming_refused_with_a_latched_fault(robot):
    d = Driver(robot)
    d.tick(Command(mode="arm", t=d.t))
    d.until("ready")
    d.tick(Command(vy=0.1, t=d.t, ttl=10.0), n=20)
    rec = d.tick(Command(mode="disarm", t=d.t))
    assert rec.state == "disarmed" and not rec.torque
    d.s.sup.latch("bus", "test")
    d.tick(Command(mode="arm", t=d.t))
    assert d.recs[-1].state == "disarmed"
    d.tick(Command(mode="reset", t=d.t))
    d.tick(Command(mode="arm", t=d.t))
    assert d.recs[-1].state == "calibrating"


def test_imu_loss_sits_the_robot_down(robot):
    d = Driver(robot)
    d.tick(Command(mode="arm", t=d.t))
    d.until("ready")
    d.tick(Command(vy=0.1, t=d.t, ttl=10.0), n=50)
    for _ in range(robot.supervisor.imu_fault_ticks):
        d.tick(None, imu=None)
    assert d.recs[-1].state == "sitting" and "imu" in d.recs[-1].faults
    d.until("disarmed", None, limit=1500)


def test_calibration_times_out_when_the_robot_is_not_still(robot):
    d = Driver(robot)
    d.tick(Command(mode="arm", t=d.t))
    rng = np.random.default_rng(1)
    for _ in range(int((robot.loop.calibration_timeout + 1) / robot.dt)):
        shaky = ImuSample(t=d.t, accel=np.array([0.0, 0.0, G]) + rng.normal(0, 2.0, 3),
                          gyro=rng.normal(0, 0.3, 3))
        d.tick(None, imu=shaky)
        if d.recs[-1].state != "calibrating":
            break
    assert d.recs[-1].state == "disarmed" and "calibration" in d.recs[-1].faults


def test_fail_leg_switches_to_the_five_leg_gait(robot):
    d = Driver(robot)
    d.tick(Command(mode="arm", t=d.t))
    d.until("ready")
    d.tick(Command(mode="fail_leg", leg=1, t=d.t))
    d.until("five_leg_transition")
    d.until("ready")
    assert d.s.gp.kind == "five_leg" and d.s.gp.failed_leg == 1
    walk = Command(vy=0.06, t=d.t, ttl=100.0)
    d.tick(walk, n=300)
    recs = d.recs[-300:]
    assert all(not r.stance[1] for r in recs)
    assert all(r.stance.sum() >= 4 for r in recs)
    assert min(r.margin for r in recs) > 0.01
    q = np.array(d.targets[-400:])
    assert np.abs(np.diff(q, axis=0)).max() < 0.1       # no jump through the transition


def test_step_is_deterministic(robot):
    runs = []
    for _ in range(2):
        d = Driver(robot)
        d.tick(Command(mode="arm", t=d.t))
        d.until("ready")
        tilt = ImuSample(t=0.0, accel=np.array([0.0, G * 0.2, G * 0.98]), gyro=np.zeros(3))
        d.tick(Command(vy=0.1, t=d.t, ttl=100.0), imu=tilt, n=150)
        runs.append(np.array(d.targets))
    assert np.array_equal(runs[0], runs[1])


def test_the_tick_output_is_the_log_record(robot):
    d = Driver(robot)
    d.tick(Command(mode="arm", t=d.t))
    d.until("ready")
    rec = d.tick(n=5)
    row = rec.as_dict()
    assert list(row) == list(ctl.TickOutput._fields)
    assert row["state"] == "ready" and row["torque"] is True and row["action"] == "none"
    assert row["stance"].shape == (6,) and row["stance"].all()     # six feet down, ready
    assert np.array_equal(row["targets"], d.targets[-1])
    assert math.isfinite(row["margin"]) and row["margin"] > 0.02


@pytest.mark.parametrize("gain", [1.0, 0.0])
def test_heading_hold_turns_against_a_yaw_disturbance(robot, gain):
    from hexapod.firmware_py.config import load_yaml_dict, parse_robot_config
    d = load_yaml_dict()
    d["gait"]["heading_hold_gain"] = gain
    cfg = parse_robot_config(d)
    drv = Driver(cfg)
    drv.tick(Command(mode="arm", t=drv.t))
    drv.until("ready")
    walk = Command(vy=0.1, t=drv.t, ttl=100.0)
    drv.tick(walk, n=20)
    spin = ImuSample(t=0.0, accel=np.array([0.0, 0.0, G]), gyro=np.array([0.0, 0.0, 0.05]))
    drv.tick(walk, imu=spin, n=200)          # the body turns left (slip): 0.05 rad/s
    wz = drv.recs[-1].twist[2]
    if gain > 0:
        assert wz < -0.03                    # turning back right
        assert drv.recs[-1].heading_ref is not None
    else:
        assert wz == 0.0
    # a commanded yaw rate releases the hold
    drv.tick(Command(vy=0.1, yaw_rate=0.2, t=drv.t, ttl=100.0), n=5)
    assert drv.recs[-1].heading_ref is None


def test_without_read_back_the_stand_up_starts_from_the_sitting_pose(robot):
    d = Driver(robot, joints=None)
    d.tick(Command(mode="arm", t=d.t))
    d.until("standing_up")
    k0 = len(d.targets) - 1
    d.until("ready")
    q = np.array(d.targets[k0 - 1:])
    assert np.allclose(q[0], d.s.params.q_sit)
    assert np.abs(np.diff(q, axis=0)).max() <= robot.loop.stand_joint_speed * robot.dt * 1.0001


@pytest.mark.parametrize("mode", ["shift", "clip"])
def test_compensation_overflow_on_a_slope(robot, mode):
    from hexapod.firmware_py.config import load_yaml_dict, parse_robot_config
    d = load_yaml_dict()
    d["loop"]["compensation_overflow"] = mode
    cfg = parse_robot_config(d)
    drv = Driver(cfg)
    a = math.atan(4.0 / 12.0)                  # facing up a 4/12 roof: nose up
    slope = ImuSample(t=0.0, accel=np.array([0.0, G * math.sin(a), G * math.cos(a)]),
                      gyro=np.zeros(3))
    # armed on the roof: an accelerometer that turns 18 deg with a still gyro is a
    # linear acceleration -- a slide (fault slip, issue 11) -- not a roof
    drv.tick(Command(mode="arm", t=drv.t), imu=slope)
    for _ in range(2000):
        if drv.tick(None, imu=slope).state == "ready":
            break
    drv.tick(None, imu=slope, n=300)          # standing: full tilt allowed
    stand_tilt = drv.recs[-1].comp_rx
    assert stand_tilt < -math.radians(2.0)
    drv.tick(Command(vy=0.1, t=drv.t, ttl=100.0), imu=slope, n=400)
    rec = drv.recs[-1]
    rx_lo, rx_hi, _, _ = drv.s.params.comp_box(drv.s.gp)
    assert rec.state == "walking" and rx_lo - 1e-12 <= rec.comp_rx <= rx_hi + 1e-12
    if mode == "shift":
        assert rec.shift[1] > 0.005        # body moved uphill (+y) instead
    else:
        assert rec.shift == (0.0, 0.0)
    q = np.array(drv.targets[-450:])
    assert np.abs(np.diff(q, axis=0)).max() < math.radians(3.0)   # no jump at the switch


def test_a_second_failed_leg_sits_the_robot_down(robot):
    d = Driver(robot)
    d.tick(Command(mode="arm", t=d.t))
    d.until("ready")
    d.tick(Command(mode="fail_leg", leg=1, t=d.t))
    d.until("five_leg_transition")
    d.until("ready")
    d.tick(Command(mode="fail_leg", leg=4, t=d.t))
    d.until("sitting", None, limit=10)
    assert "legs" in d.recs[-1].faults
    # the five-leg compensation tilts the body ~8 deg against its feet while the (fixed)
    # IMU says level: the support plane is ~8 deg steep, so the robot sits in place and
    # keeps the torque on (sit_torque_off_max_pitch_deg); the operator's disarm drops it
    d.tick(n=500)
    assert d.recs[-1].state == "sitting" and d.recs[-1].torque
    assert d.tick(Command(mode="disarm", t=d.t)).state == "disarmed"
    assert not d.recs[-1].torque


def test_re_arming_after_an_emergency_disarm_starts_clean(robot):
    d = Driver(robot)
    d.tick(Command(mode="arm", t=d.t))
    d.until("ready")
    a = math.radians(15)
    tilt = ImuSample(t=0.0, accel=np.array([0.0, G * math.sin(a), G * math.cos(a)]),
                     gyro=np.zeros(3))
    d.tick(None, imu=tilt, n=300)
    assert d.s.pose.tilt_rx < -math.radians(1.0)
    d.tick(Command(mode="disarm", t=d.t))
    d.tick(Command(mode="arm", t=d.t))
    d.until("ready")
    assert d.s.pose.tilt_rx == 0.0 and d.s.pose.shift_x == 0.0 and d.s.pose.shift_y == 0.0
    q = np.array(d.targets[-3:])
    assert np.abs(np.diff(q, axis=0)).max() < math.radians(1.0)   # no jump into ready


def test_the_attitude_integrates_the_imu_time_stamps_not_the_loop_dt(robot):
    """The filter integrates each new sample over the IMU's own interval. A held
    sample (an IMU slower than the loop) is integrated once, and a loop dt that
    does not match the IMU's clock (here twice too long) does not scale the yaw."""
    from hexapod.firmware_py import attitude
    spin = np.array([0.0, 0.0, 0.5])                      # rad/s about +z
    yaws = {}
    for hold, loop_dt in ((1, robot.dt), (2, robot.dt), (1, 2 * robot.dt)):
        s = ctl.init_controller(robot)
        t = 0.0
        for k in range(100):
            t += robot.dt
            t_imu = robot.dt * (1 + (k // hold) * hold)       # a new sample every `hold` ticks
            smp = ImuSample(t=t_imu, accel=np.array([0.0, 0.0, G]), gyro=spin)
            ctl.step(s, ctl.Sample(t=t, imu=smp, voltage=8.0), None, loop_dt)
        yaws[(hold, loop_dt)] = attitude.yaw(s.att)
    expected = 0.5 * 0.99                                     # 99 IMU intervals of 10 ms
    for key, yaw in yaws.items():
        assert yaw == pytest.approx(expected, rel=0.03), key


def test_a_frozen_imu_is_an_imu_fault(robot):
    d = Driver(robot)
    d.tick(Command(mode="arm", t=d.t))
    d.until("ready")
    frozen = dataclasses.replace(LEVEL, t=d.t)
    for _ in range(40):                                     # 0.4 s of the same sample
        d.t += d.dt
        smp = ctl.Sample(t=d.t, imu=frozen, bus_ok=True, voltage=8.0)
        rec = ctl.step(d.s, smp, None, d.dt)
    assert "imu" in rec.faults


def test_no_command_outlives_the_ttl_cap(robot):
    """A client asking for ttl=1e9 still stops after loop.command_ttl_max_s."""
    d = Driver(robot)
    d.tick(Command(mode="arm", t=d.t))
    d.until("ready")
    once = Command(vy=0.08, t=d.t, ttl=0.9)         # <= 1 s: the Driver does not re-stamp
    d.tick(once, n=50)
    assert d.recs[-1].state == "walking"
    forever = Command(vy=0.08, t=d.t, ttl=1e9)
    d.s.last_cmd = None
    ctl.step(d.s, ctl.Sample(t=d.t, imu=dataclasses.replace(LEVEL, t=d.t),
                                         voltage=8.0), forever, d.dt)
    for _ in range(int(4.0 / d.dt)):                # nobody re-sends for 4 s
        d.tick(None)
    assert d.recs[-1].state == "ready"           # without the cap: still walking


def test_sit_while_calibrating_disarms_instead_of_standing_up(robot):
    d = Driver(robot)
    d.tick(Command(mode="arm", t=d.t))
    assert d.tick().state == "calibrating"
    d.tick(Command(mode="sit", t=d.t))
    for _ in range(int(5.0 / d.dt)):
        rec = d.tick()
        assert rec.state == "disarmed" and not rec.torque


def test_a_stalled_tick_does_not_make_the_stand_up_ramp_jump(robot):
    d = Driver(robot)
    d.tick(Command(mode="arm", t=d.t))
    d.until("standing_up")
    d.tick(n=5)
    before = d.targets[-1].copy()
    d.t += 0.5 + d.dt                                 # the loop stalled for half a second
    smp = ctl.Sample(t=d.t, imu=dataclasses.replace(LEVEL, t=d.t), voltage=8.0)
    _out = ctl.step(d.s, smp, None, 0.5 + d.dt)
    q = _out.targets
    jump = np.abs(q - before).max()
    assert jump <= robot.loop.stand_joint_speed * 3 * robot.dt + 1e-9   # <= ~2 periods' worth


def test_no_stand_up_without_joint_read_back(robot):
    """After a restart nobody knows where the legs are: without a read-back the ramp
    would start from a guess, so the controller refuses to stand (latched fault)."""
    assert robot.loop.require_joint_readback
    d = Driver(robot)
    d.joints = None                                    # the servo read-back fails
    d.tick(Command(mode="arm", t=d.t))
    for _ in range(int(5.0 / d.dt)):
        rec = d.tick()
        assert rec.state in ("calibrating", "disarmed") and not rec.torque
    assert "readback" in rec.faults and rec.state == "disarmed"
    from hexapod.firmware_py.config import load_yaml_dict, parse_robot_config
    raw = load_yaml_dict()
    raw["loop"]["require_joint_readback"] = False      # e.g. a bus without read-back
    d2 = Driver(parse_robot_config(raw))
    d2.joints = None
    d2.tick(Command(mode="arm", t=d2.t))
    assert d2.until("ready").state == "ready"


def test_bus_down_freezes_the_targets_and_the_gait_so_the_reconnect_does_not_jump(robot):
    d = Driver(robot)
    d.tick(Command(mode="arm", t=d.t))
    d.until("ready")
    walk = Command(vy=0.08, t=d.t, ttl=100.0)
    d.tick(walk, n=120)
    normal_step = np.abs(np.diff(np.array(d.targets[-60:]), axis=0)).max()
    held = d.targets[-1].copy()
    d.tick(walk, n=50, bus_ok=False)                 # half a second without a bus
    assert all(np.array_equal(q, held) for q in d.targets[-50:])
    assert d.recs[-1].frozen and "bus" in d.recs[-1].faults
    d.tick(walk, n=1)                                # the link is back
    assert np.abs(d.targets[-1] - held).max() <= normal_step + 1e-9
    assert d.recs[-1].action == "hold"            # latched: the walk stops


@pytest.mark.parametrize("stale_s, faulted", [(None, True), (0.3, False)])
def test_imu_staleness_limit_comes_from_config(robot, stale_s, faulted):
    """A 5 Hz IMU is an IMU failure with the default loop.imu_stale_s (0.1 s) and is
    accepted when the config allows 0.3 s between samples."""
    cfg = robot if stale_s is None else dataclasses.replace(
        robot, loop=dataclasses.replace(robot.loop, imu_stale=stale_s))
    assert robot.loop.imu_stale < 0.2 < 0.3
    d = Driver(cfg)
    d.tick(Command(mode="arm", t=d.t))
    d.until("ready")
    smp = LEVEL
    faults = set()
    for k in range(200):                                    # 2 s, a new sample every 0.2 s
        d.t += d.dt
        if k % 20 == 0:
            smp = dataclasses.replace(LEVEL, t=d.t)
        rec = ctl.step(d.s, ctl.Sample(t=d.t, imu=smp, bus_ok=True, voltage=8.0),
                               None, d.dt)
        faults.update(rec.faults)
    assert ("imu" in faults) == faulted
