"""The controller tick: ``step(state, sample, command, dt) -> (state, targets, record)``.

One tick = attitude update (Mahony) + supervisor + state machine + gait +
stability margin + posture (fuzzy PD) + body-pose IK for the 18 joints. No
I/O: ``loop.py`` reads the HAL into a ``Sample`` and writes the targets; replay
and tests call ``step`` directly. Deterministic: the same states, samples,
commands and dts give the same outputs.

For speed (no per-tick object churn) ``step`` updates ``state`` in place and
returns it; take ``state.copy()`` first if you need the state before the tick.

State machine (``state.mode``)::

    disarmed --arm--> calibrating --calibrated & converged--> standing_up
        ^                 | (timeout: fault "calibration")        | ramp done
        |                 v                                       v
        +---------- sitting <----sit / supervisor SIT----- ready <--> walking
        ^                                                  (twist != 0 / == 0 and stopped)
        +---- disarm command / supervisor DISARM (from any state: torque off at once)

* calibrating: the robot must stand still; ``attitude.start_gyro_calibration``
  runs; arming requires ``calibrated and converged``.
* standing_up: a joint-space ramp from the joint positions read back from the
  bus (``sample.joints``), or else from the last commanded pose (at boot: the
  sitting pose, or ``init_controller(q_initial=...)``), to the
  standing pose; smoothstep profile whose peak joint speed is
  ``cfg.loop.stand_joint_speed`` -- never a jump.
* ready: six feet on the neutral footholds, posture control active.
* walking: the gait runs with the (ramped) command twist; a zero / expired
  command or a supervisor HOLD ramps down, the feet return to the neutral
  footholds, and only then is the state ``ready`` again.
* sitting: stop walking, relax the posture compensation, ramp the joints to
  the sitting pose (body at ``cfg.loop.sit_ride_height``, feet as far out as
  the joint limits need, ``sitting_pose``), then disarm (torque off).
* supervisor decisions (``supervisor.py``) are applied every tick: HOLD forces
  the twist to zero, CROUCH also lowers the body by ``cfg.loop.crouch_drop``,
  SIT starts sitting, DISARM switches torque off at once.
* heading hold: walking straight (no yaw rate commanded) the estimated
  heading at the start of the walk is held (``cfg.gait.heading_hold_gain``).
* A leg marked failed (``Command(mode="fail_leg")`` or ``cfg.gait.failed_leg``)
  switches to the five-leg gait once the robot is ``ready``: the body first
  shifts away from the failed leg with all six feet down, then the failed foot
  is lifted to its parked position (``five_leg_transition``), then ``ready``.
* touch-down (``touchdown.py``, with foot contact sensors and
  ``cfg.touchdown.enabled``): each foot finds the ground at the end of its
  swing (lowered until contact, the gait paused meanwhile) and keeps that
  height offset; a foot that finds no ground within ``max_depth`` stops the
  walk (fault ``foothold``, HOLD).

Posture compensation and the joint limits: at the vendor standing pose the
femur has only ~15 deg (about 19 mm of foot lift) before its -45 deg limit, and
the swing height h and the compensation tilt compete for it. Standing still
the compensation is limited only by the supporting legs (bisection back-off
when a stance leg would leave its limits; about 5 deg on a 4/12 roof).
Walking, it is kept inside ``ControllerParams.comp_box`` -- the tilt at which
every working leg can still lift its foot h above its neutral foothold
(+-0.6 deg with h = 15 mm); the tilt slews into that box when walking starts.
What the box forbids is not lost with ``cfg.loop.compensation_overflow:
shift`` (default): the body is translated instead, by the amount that puts the
CoG where the full tilt about the ground pivot would have put it
(``_equivalent_shift``; up to ~19 mm for the 12 deg limit), and the CoG error
fed back to the posture controller includes that shift. In the sim on 4/12
this halves the CoG offset while walking (-28 -> -13 mm) and raises the minimum
true stability margin 61 -> 71 mm (6/12: 46 -> 58 mm). ``clip`` drops it (the
paper-literal tilt-only compensation). A taller stance
(``cfg.gait.stance_height_mm``, e.g. 115 mm: +-4 deg) widens the box.

Targets: (6, 3) model joint angles, rad, always finite and inside the joint
limits. ``record["torque"]`` says whether the servos should be powered
(False in disarmed / calibrating).
"""
import math
from typing import Any, Dict, NamedTuple, Optional, Tuple

import numpy as np

from . import attitude, gait, kinematics, posture, stability, supervisor, touchdown
from .commands import Command

DISARMED, CALIBRATING, STANDING_UP, READY, WALKING, SITTING, FIVE_LEG_TRANSITION = (
    "disarmed", "calibrating", "standing_up", "ready", "walking", "sitting",
    "five_leg_transition")
MODES = (DISARMED, CALIBRATING, STANDING_UP, READY, WALKING, SITTING, FIVE_LEG_TRANSITION)
ON_FEET = (READY, WALKING, FIVE_LEG_TRANSITION)
CROUCH_RATE = 0.02      # m/s, body lowering / raising speed for a crouch
BACKOFF_ITERATIONS = 5   # posture back-off bisection steps at a joint limit
SHIFT_TIME = 1.0        # s, five-leg transition: body shift, then leg lift (each)
MAX_DT_PERIODS = 2.0    # a tick never advances ramps/slews by more than this many periods


class Sample(NamedTuple):
    """What the loop read from the HAL this tick."""
    t: float                                   # HAL clock time, s
    imu: Any = None                            # hal.ImuSample, or None (read failed)
    bus_ok: bool = True                        # the previous servo write succeeded
    joints: Optional[np.ndarray] = None        # (6, 3) read-back joint angles, or None
    voltage: Optional[float] = None            # V, or None
    contacts: Optional[np.ndarray] = None      # (6,) bool foot contacts, or None (no sensors)


def sitting_pose(cfg, feet_stand: np.ndarray) -> np.ndarray:
    """(6, 3) joint angles with the body at ``cfg.loop.sit_ride_height``.

    The feet keep their standing direction from the hip and move outward just
    as far as needed for the joints to reach (the femur cannot rise more than
    45 deg, so a low body needs the feet further out).
    """
    hips = cfg.geometry.hips
    base = np.array(feet_stand, float)
    d = base[:, :2] - hips[:, :2]
    best = None
    for k in range(0, 41):
        feet = base.copy()
        feet[:, :2] = hips[:, :2] + d * (1.0 + 0.025 * k)
        feet[:, 2] = -cfg.loop.sit_ride_height
        ik = kinematics.legs_ik(cfg, feet)
        if ik.all_ok:
            return ik.angles
        if best is None:
            best = ik.angles
    return best


class ControllerParams:
    """Everything derived once from the config (shared, read-only)."""

    def __init__(self, cfg, controller: Optional[str] = None, swing: Optional[str] = None,
                 gait_kind: Optional[str] = None):
        self.cfg = cfg
        self.ap = attitude.AttitudeParams.from_config(cfg)
        self.pp = posture.PostureParams.from_config(cfg, controller=controller)
        self.sp = supervisor.SupervisorParams.from_config(cfg)
        self.swing = swing
        self.gait_kind = gait_kind
        self.q_stand = kinematics.standing_joint_angles(cfg)
        self.feet_stand = kinematics.standing_feet(cfg)
        height = float(getattr(cfg.gait, "stance_height", 0.0))
        if height > 0.0:
            self.feet_stand[:, 2] = -height
            ik = kinematics.legs_ik(cfg, self.feet_stand)
            if not ik.all_ok:
                raise ValueError("gait.stance_height_mm: %.1f mm cannot be reached by the legs "
                                 "at the standing foot radius" % (height * 1e3))
            self.q_stand = ik.angles
        self.q_sit = sitting_pose(cfg, self.feet_stand)
        self.cog = tuple(float(v) for v in cfg.mass.cog_offset)
        self.stand_speed = cfg.loop.stand_joint_speed
        self.cal_timeout = cfg.loop.calibration_timeout
        self.ttl = cfg.loop.command_ttl
        self.require_readback = bool(getattr(cfg.loop, "require_joint_readback", True))
        self.readback_max_age = float(getattr(cfg.loop, "readback_max_age", 1.0))
        self.imu_stale = float(getattr(cfg.loop, "imu_stale", 0.1))
        self.ttl_max = float(getattr(cfg.loop, "command_ttl_max", self.ttl))
        self.crouch_drop = cfg.loop.crouch_drop
        self.heading_gain = float(getattr(cfg.gait, "heading_hold_gain", 0.0))
        self.overflow = getattr(cfg.loop, "compensation_overflow", "clip")
        self._boxes: Dict[Any, Tuple[float, float, float, float]] = {}
        self.gp = self.gait_params(cfg.gait.failed_leg)
        self.tp = getattr(cfg, "touchdown", None) or touchdown.TouchdownConfig()
        self.comp_box(self.gp)

    def comp_box(self, gp: gait.GaitParams) -> Tuple[float, float, float, float]:
        """(rx_lo, rx_hi, ry_lo, ry_hi), rad: compensation angles the legs can follow.

        The posture compensation must leave every working leg room to lift its
        foot ``h`` above its neutral foothold (the femur limit is close at the
        standing pose; without this the swing feet drag on a slope). Found once
        per gait by bisection along each axis, then shrunk until the four
        corners are feasible too; cached.
        """
        key = (gp.failed_leg, gp.height)
        box = self._boxes.get(key)
        if box is not None:
            return box
        lifted = gp.neutral.copy()
        lifted[:, 2] += gp.height
        work = np.ones(6, bool)
        if gp.failed_leg >= 0:
            work[gp.failed_leg] = False
        pivot = posture.posture_pivot(self.pp, gp.neutral)
        lim = self.pp.max_compensation

        def ok(rx: float, ry: float) -> bool:
            r = kinematics.legs_ik(self.cfg, kinematics.body_pose_feet(lifted, rx=rx, ry=ry,
                                                                      pivot=pivot))
            return bool((r.reachable & r.in_limits)[work].all())

        if not ok(0.0, 0.0):
            box = (0.0, 0.0, 0.0, 0.0)
        else:
            edges = []
            for axis, sign in ((0, -1.0), (0, 1.0), (1, -1.0), (1, 1.0)):
                lo, hi = 0.0, lim
                if ok(*((sign * hi, 0.0) if axis == 0 else (0.0, sign * hi))):
                    edges.append(sign * hi)
                    continue
                for _ in range(12):
                    mid = 0.5 * (lo + hi)
                    if ok(*((sign * mid, 0.0) if axis == 0 else (0.0, sign * mid))):
                        lo = mid
                    else:
                        hi = mid
                edges.append(sign * lo)
            rx_lo, rx_hi, ry_lo, ry_hi = edges
            for _ in range(30):
                if all(ok(a, b) for a in (rx_lo, rx_hi) for b in (ry_lo, ry_hi)):
                    break
                rx_lo, rx_hi, ry_lo, ry_hi = (0.9 * rx_lo, 0.9 * rx_hi, 0.9 * ry_lo, 0.9 * ry_hi)
            box = (rx_lo, rx_hi, ry_lo, ry_hi)
        self._boxes[key] = box
        return box

    def gait_params(self, failed_leg: int) -> gait.GaitParams:
        kind = "five_leg" if failed_leg >= 0 else self.gait_kind
        return gait.GaitParams.from_config(self.cfg, kind=kind, failed_leg=failed_leg,
                                           neutral=self.feet_stand, swing=self.swing)


class ControllerState:
    """Mutable controller state (see module docstring)."""

    __slots__ = ("params", "mode", "t", "att", "post", "gp", "gs", "sup", "decision", "q_cmd",
                 "ramp_q0", "ramp_q1", "ramp_T", "ramp_t", "crouch", "comp_rx", "comp_ry",
                 "pivot", "margin", "ik_ok", "last_cmd", "cal_t", "trans_from", "trans_to",
                 "trans_stage", "trans_t", "ticks", "stance", "heading_ref", "shift_x",
                 "shift_y", "park_blend", "imu_t", "imu_fresh_t", "readback_t", "td")

    def __init__(self, params: ControllerParams, q_initial: Optional[np.ndarray] = None):
        p = params
        self.params = p
        self.mode = DISARMED
        self.t = 0.0
        self.att = attitude.init_attitude(p.ap)
        self.post = posture.init_posture(p.pp)
        self.gp = p.gp
        self.gs = gait.init_gait(p.gp)
        self.sup = supervisor.init_supervisor(p.sp, p.gp.failed_leg)
        self.decision = supervisor.Decision(supervisor.NONE, (), (), p.gp.failed_leg)
        # last commanded pose; with no read-back at boot the robot is assumed sat down
        self.q_cmd = np.array(p.q_sit if q_initial is None else q_initial, float)
        self.ramp_q0 = self.q_cmd.copy()
        self.ramp_q1 = self.q_cmd.copy()
        self.ramp_T = self.ramp_t = 0.0
        self.crouch = 0.0
        self.comp_rx = self.comp_ry = 0.0
        self.pivot = posture.posture_pivot(p.pp, self.gp.neutral)
        self.margin = float("inf")
        self.ik_ok = True
        self.last_cmd: Optional[Command] = None
        self.cal_t = 0.0
        self.trans_from = self.trans_to = None
        self.trans_stage = 0
        self.trans_t = 0.0
        self.ticks = 0
        self.stance = np.ones(6, bool)
        self.heading_ref: Optional[float] = None
        self.shift_x = self.shift_y = 0.0       # body shift replacing tilt the box forbids
        self.park_blend = 0.0    # failed foot: 0 follows the body pose (on the ground), 1 body-fixed
        self.imu_t: Optional[float] = None      # time stamp of the last IMU sample used
        self.imu_fresh_t = 0.0                   # loop time when a new IMU sample last came
        self.readback_t: Optional[float] = None  # last joint read-back while calibrating
        self.td = touchdown.TouchdownState()     # foothold height offsets (touchdown.py)

    def copy(self) -> "ControllerState":
        c = ControllerState.__new__(ControllerState)
        for k in self.__slots__:
            v = getattr(self, k)
            if isinstance(v, np.ndarray):
                v = v.copy()
            elif isinstance(v, (gait.GaitState, touchdown.TouchdownState)):
                v = v.copy()
            elif isinstance(v, supervisor.SupervisorState):
                s = supervisor.SupervisorState(v.failed_leg)
                s.latched = dict(v.latched)
                s.imu_bad, s.bus_bad, s.margin_bad = v.imu_bad, v.bus_bad, v.margin_bad
                s.ik_bad, s.battery_bad = v.ik_bad, v.battery_bad
                s.battery_unknown = v.battery_unknown
                v = s
            setattr(c, k, v)
        return c


def init_controller(cfg, controller: Optional[str] = None, swing: Optional[str] = None,
                    gait_kind: Optional[str] = None,
                    q_initial: Optional[np.ndarray] = None) -> ControllerState:
    """A disarmed controller. ``controller`` / ``swing`` / ``gait_kind`` override the config."""
    return ControllerState(ControllerParams(cfg, controller, swing, gait_kind), q_initial)


def _start_ramp(s: ControllerState, q0: np.ndarray, q1: np.ndarray) -> None:
    s.ramp_q0 = np.array(q0, float)
    s.ramp_q1 = np.array(q1, float)
    dq = float(np.max(np.abs(s.ramp_q1 - s.ramp_q0)))
    # smoothstep peaks at 1.5x the mean speed
    s.ramp_T = max(1.5 * dq / s.params.stand_speed, 0.1)
    s.ramp_t = 0.0


def _ramp(s: ControllerState, dt: float) -> Tuple[np.ndarray, bool]:
    s.ramp_t += dt
    x = min(1.0, s.ramp_t / s.ramp_T)
    k = x * x * (3.0 - 2.0 * x)
    return s.ramp_q0 + (s.ramp_q1 - s.ramp_q0) * k, x >= 1.0


def _handle_mode_request(s: ControllerState, cmd: Command, sample: Sample) -> None:
    m = cmd.mode
    if m == "disarm":
        s.mode = DISARMED
    elif m == "arm" and s.mode == DISARMED:
        if not s.sup.latched:
            s.mode = CALIBRATING
            s.cal_t = 0.0
            s.readback_t = None
            s.att = attitude.start_gyro_calibration(s.params.ap, s.att)
    elif m == "sit" and s.mode in (STANDING_UP, READY, WALKING, FIVE_LEG_TRANSITION):
        s.mode = SITTING
        s.ramp_T = 0.0
    elif m == "sit" and s.mode == CALIBRATING:
        s.mode = DISARMED          # not stood up yet: a sit request must never stand it up
    elif m == "reset" and s.mode in (READY, DISARMED) and not cmd.moving:
        supervisor.clear_faults(s.sup)
        touchdown.clear_missing(s.td)      # a foot still without ground flags it again
    elif m == "fail_leg":
        s.sup.failed_leg = cmd.leg


def step(state: ControllerState, sample: Sample, command: Optional[Command],
         dt: float) -> Tuple[ControllerState, np.ndarray, Dict[str, Any]]:
    """One controller tick (see module docstring). Returns (state, targets (6, 3) rad, record)."""
    s = state
    p = s.params
    cfg = p.cfg
    if not (dt >= 0.0 and math.isfinite(dt)):
        dt = 0.0
    # A stalled tick (an overrun, a blocking I/O retry) must not make the ramps
    # and slews jump: time beyond MAX_DT_PERIODS control periods is not made up.
    # (The attitude filter integrates the IMU's own sample interval below.)
    dt_loop = dt
    dt = min(dt, MAX_DT_PERIODS * p.cfg.dt)
    s.t = sample.t
    s.ticks += 1

    # -- attitude: integrate over the IMU's own sample interval, once per sample.
    # A sample returned twice (the IMU is slower than the loop, or held) is not
    # integrated twice; a sample time that jumps (re-initialised chip, lost
    # samples) is integrated over the loop dt at most. No new sample for
    # p.imu_stale (loop.imu_stale_s) counts as an IMU failure for the supervisor
    # (so an IMU slower than 1 / imu_stale_s cannot be used); the IMU interval is
    # integrated up to p.imu_stale.
    imu = sample.imu
    if imu is not None:
        t_imu = float(imu.t)
        if s.imu_t is None or t_imu > s.imu_t:
            dti = dt_loop if s.imu_t is None else t_imu - s.imu_t
            if not dti <= p.imu_stale:       # lost samples / re-initialised chip
                dti = min(dt_loop, p.imu_stale)
            s.att = attitude.update_attitude(p.ap, s.att, imu.accel, imu.gyro, dti, imu.mag)
            s.imu_t = t_imu
            s.imu_fresh_t = sample.t
        elif t_imu < s.imu_t - 1.0 or sample.t - s.imu_fresh_t > p.imu_stale:
            imu = None
            if t_imu < s.imu_t - 1.0:        # the clock of the IMU restarted: resync
                s.imu_t = None
    att = s.att
    rx, ry = attitude.tilt(att)
    R = attitude.rotation(att)

    # -- command: mode request once per command object; the twist expires
    if command is not None and command is not s.last_cmd:
        s.last_cmd = command
        if command.mode is not None:
            _handle_mode_request(s, command, sample)
    cmd = s.last_cmd
    vx = vy = wz = 0.0
    expired = False
    if cmd is not None and cmd.moving:
        if cmd.expired(sample.t, p.ttl, p.ttl_max):
            expired = True
        else:
            vx, vy, wz = cmd.vx, cmd.vy, cmd.yaw_rate

    # -- supervisor (margin and IK flags are from the previous tick)
    mode = s.mode
    obs = supervisor.Observation(
        imu_ok=imu is not None, bus_ok=sample.bus_ok,
        attitude_valid=att.converged and att.calibrated, pitch=rx, roll=ry,
        on_feet=mode in ON_FEET, margin=s.margin, ik_ok=s.ik_ok, voltage=sample.voltage,
        command_expired=expired and mode == WALKING, failed_leg=-1)
    s.sup, dec = supervisor.supervise(p.sp, s.sup, obs)
    s.decision = dec
    act = dec.action
    if act >= supervisor.DISARM:
        s.mode = DISARMED
    elif act >= supervisor.SIT and s.mode in (STANDING_UP, READY, WALKING, FIVE_LEG_TRANSITION):
        s.mode = SITTING
        s.ramp_T = 0.0
    if act != supervisor.NONE:
        vx = vy = wz = 0.0
    crouch_target = p.crouch_drop if act == supervisor.CROUCH else 0.0

    # -- state machine
    mode = s.mode
    torque = True
    feet = None
    targets = None
    margin = float("inf")
    ik_ok = True
    # Bus down (the last write failed): hold everything -- targets, gait phase,
    # ramps -- until it is back. The servos keep their last targets on their own;
    # advancing the gait or a ramp meanwhile would make the first write after a
    # reconnect jump. The supervisor still counts the failures ("bus": HOLD).
    frozen = not sample.bus_ok and mode not in (DISARMED, CALIBRATING)
    if frozen:
        targets = s.q_cmd
        margin, ik_ok = s.margin, s.ik_ok
    elif mode == DISARMED:
        torque = False
        if sample.joints is not None:
            s.q_cmd = np.array(sample.joints, float)
        targets = s.q_cmd
    elif mode == CALIBRATING:
        torque = False
        if sample.joints is not None:
            s.q_cmd = np.array(sample.joints, float)
            s.readback_t = sample.t
        targets = s.q_cmd
        s.cal_t += dt
        att = s.att                       # a request this tick may have restarted it
        if att.calibrated and att.converged and not att.calibrating:
            if p.require_readback and (s.readback_t is None
                                       or sample.t - s.readback_t > p.readback_max_age):
                # Without knowing where the legs are, the stand-up ramp would start
                # from a guess (the sitting pose): a robot left standing would drop.
                s.sup.latch("readback", "no joint read-back from the servos before "
                                        "standing up (loop.require_joint_readback)")
                s.mode = DISARMED
            else:
                s.mode = STANDING_UP
                _start_ramp(s, s.q_cmd, p.q_stand)
                torque = True
        elif s.cal_t > p.cal_timeout:
            s.sup.latch("calibration", "IMU not calibrated/converged after %.1f s" % s.cal_t)
            s.mode = DISARMED
    elif mode == STANDING_UP:
        targets, done = _ramp(s, dt)
        if done:
            # the ramp ends on the plain standing pose: no compensation carried over
            # (e.g. from before an emergency disarm)
            s.mode = READY
            s.gs = gait.init_gait(s.gp)
            s.td = touchdown.TouchdownState()
            s.post = posture.init_posture(p.pp)
            s.comp_rx = s.comp_ry = s.shift_x = s.shift_y = s.crouch = 0.0
            s.heading_ref = None
    elif mode == SITTING:
        # finish the steps first (not with a foot over an edge: the sit ramp starts
        # from where the legs are); no more probing, the offsets stay as they are
        touchdown.stop_search(s.td)
        if s.gs.active and not (p.tp.stop_on_missing and s.td.missing.any()):
            feet, stance = gait.step(s.gp, s.gs, 0.0, 0.0, 0.0, dt)
            feet = _touchdown_frozen(s, feet)
        elif s.comp_rx != 0.0 or s.comp_ry != 0.0 or s.crouch != 0.0 or s.shift_x != 0.0 \
                or s.shift_y != 0.0:
            # relax the posture target; _pose slews tilt and shift after it
            s.post = posture.posture_relax(p.pp, s.post, dt)[0]
            s.crouch = max(0.0, s.crouch - CROUCH_RATE * dt)
            feet, stance = _touchdown_frozen(s, s.gs.feet), gait.stance_mask(s.gp, s.gs)
        else:
            if s.ramp_T == 0.0:
                _start_ramp(s, s.q_cmd, p.q_sit)
            targets, done = _ramp(s, dt)
            if done:
                s.mode = DISARMED
                torque = False
        if feet is not None:
            targets, ik_ok, margin = _pose(s, feet, stance, R, dt, posture_on=False)
    elif mode in (READY, WALKING):
        # a newly marked failed leg: stop, then reconfigure
        if dec.five_leg >= 0 and s.gp.failed_leg != dec.five_leg:
            vx = vy = wz = 0.0
            if s.gp.failed_leg >= 0:
                # a second failed leg: no four-leg gait here, sit down
                s.sup.latch("legs", "legs %d and %d marked failed" % (s.gp.failed_leg,
                                                                     dec.five_leg))
            elif not s.gs.active:
                _begin_five_leg(s, dec.five_leg)
        box = False
        if s.mode == FIVE_LEG_TRANSITION:
            feet, stance = _five_leg_transition(s, dt)
            feet = _touchdown_frozen(s, feet)
        else:
            wz = _heading_hold(s, vx, vy, wz)
            want = vx != 0.0 or vy != 0.0 or wz != 0.0
            if s.mode == READY and want:
                # walking needs swing headroom: first bring the compensation into
                # its walking box (slewed), then start the gait
                if _in_box(s):
                    s.mode = WALKING
                else:
                    vx = vy = wz = 0.0
            # a foot searching for the ground pauses the gait (touchdown.py)
            hold = _touchdown_hold(s, sample.contacts, dt)
            feet, stance = gait.step(s.gp, s.gs, vx, vy, wz, 0.0 if hold else dt)
            feet, stance = _touchdown(s, feet, stance, sample.contacts, dt)
            if s.mode == WALKING and not s.gs.active:
                s.mode = READY
            box = want or s.gs.active
        s.crouch += max(-CROUCH_RATE * dt, min(CROUCH_RATE * dt, crouch_target - s.crouch))
        targets, ik_ok, margin = _pose(s, feet, stance, R, dt, posture_on=True, box=box)
    elif mode == FIVE_LEG_TRANSITION:
        feet, stance = _five_leg_transition(s, dt)
        feet = _touchdown_frozen(s, feet)
        targets, ik_ok, margin = _pose(s, feet, stance, R, dt, posture_on=True)

    if targets is None:
        targets = s.q_cmd
    s.q_cmd = targets
    s.margin = margin
    s.ik_ok = ik_ok
    gs = s.gs
    record = {
        "t": sample.t, "dt": dt, "state": s.mode, "torque": torque,
        "phase": gs.phase, "gait_active": gs.active, "stance": s.stance.copy(),
        "twist": (gs.vx, gs.vy, gs.wz), "comp_rx": s.comp_rx, "comp_ry": s.comp_ry,
        "crouch": s.crouch, "margin": margin, "ik_ok": ik_ok, "pitch": rx, "roll": ry,
        "action": dec.name,
        "faults": dec.faults if len(s.sup.latched) == len(dec.latched)
        else tuple(sorted(set(dec.faults) | set(s.sup.latched))), "failed_leg": s.gp.failed_leg,
        "calibrated": att.calibrated, "converged": att.converged,
        "heading_ref": s.heading_ref, "shift": (s.shift_x, s.shift_y), "frozen": frozen,
        "foot_dz": s.td.dz.copy() if p.tp.enabled else None,
    }
    return s, targets, record


def _touchdown_hold(s: ControllerState, contacts: Optional[np.ndarray], dt: float) -> bool:
    """Pause the gait this tick: a foot is about to end its swing without ground."""
    tp = s.params.tp
    if not tp.enabled:
        return False
    du = dt / max(s.gp.t_swing, 1e-9)
    return touchdown.plan(tp, s.td, gait.swing_progress(s.gp, s.gs), du, s.gp.walking_legs,
                          contacts)


def _leg_reaches(s: ControllerState, leg: int, foot: np.ndarray) -> bool:
    """Can ``leg`` put its foot at ``foot`` (nominal body frame) with the body pose of
    the last tick (posture tilt, shift, crouch)? For a probing foot only."""
    posed = kinematics.body_pose_feet(foot[None, :], (s.shift_x, s.shift_y, -s.crouch),
                                      rx=s.comp_rx, ry=s.comp_ry, pivot=s.pivot)[0]
    try:
        kinematics.leg_ik(s.params.cfg, leg, posed)
    except kinematics.IKError:
        return False
    return True


def _touchdown_frozen(s: ControllerState, feet: np.ndarray) -> np.ndarray:
    """The feet with the current foothold offsets, nothing updated (sitting, five-leg)."""
    if not s.params.tp.enabled:
        return feet
    return touchdown.follow(s.td, feet, gait.swing_progress(s.gp, s.gs), s.gp.neutral[:, 2],
                            s.gp.walking_legs)


def _touchdown(s: ControllerState, feet: np.ndarray, stance: np.ndarray,
               contacts: Optional[np.ndarray], dt: float) -> Tuple[np.ndarray, np.ndarray]:
    """The gait's feet with the foothold offsets and the feet really on the ground
    (``touchdown.py``); latches ``foothold`` (a foot found no ground) and ``contacts``
    (the sensor reads fail, or a switch never opens)."""
    tp = s.params.tp
    if not tp.enabled:
        return feet, stance
    neutral = s.gp.neutral
    td = s.td
    out, support = touchdown.update(tp, td, feet, gait.swing_progress(s.gp, s.gs),
                                    neutral[:, 2], neutral[:, :2], s.gp.walking_legs,
                                    contacts, dt, reach_ok=lambda i, p: _leg_reaches(s, i, p))
    latched = s.sup.latched
    if tp.stop_on_missing and td.missing.any() and "foothold" not in latched:
        s.sup.latch("foothold", "no ground under foot %s within %.0f mm below the others"
                    % (", ".join(str(i) for i in np.flatnonzero(td.missing)),
                       tp.max_depth * 1e3))
    if "contacts" not in latched:
        if td.bad_reads >= tp.fault_ticks:
            s.sup.latch("contacts", "foot contact sensors: %d reads in a row failed"
                        % td.bad_reads)
        elif td.stuck.any():
            s.sup.latch("contacts", "the contact switch of foot %s never opened during a "
                        "swing (stuck closed?)" % ", ".join(str(i) for i in
                                                          np.flatnonzero(td.stuck)))
    return out, support


def _heading_hold(s: ControllerState, vx: float, vy: float, wz: float) -> float:
    """Yaw rate that holds the heading while walking straight (no yaw rate commanded).

    The reference is the estimated yaw (gyro-integrated, or magnetometer) when
    a straight walk begins; any commanded yaw rate, or standing, releases it.
    Bumps and slips otherwise turn the robot (33 deg over 1 m on ``rough``) --
    on a roof a slow turn walks it off the side. Gain ``cfg.gait.heading_hold_gain``
    (1/s, 0 = off); the correction is limited to half the yaw-rate limit.
    """
    k = s.params.heading_gain
    if k <= 0.0 or wz != 0.0 or (vx == 0.0 and vy == 0.0):
        s.heading_ref = None
        return wz
    yaw = attitude.yaw(s.att)
    if s.heading_ref is None:
        s.heading_ref = yaw
        return 0.0
    err = (s.heading_ref - yaw + math.pi) % (2.0 * math.pi) - math.pi
    lim = 0.5 * s.gp.max_yaw_rate
    return max(-lim, min(lim, k * err))


def _equivalent_shift(p: "ControllerParams", pivot: np.ndarray, drx: float, dry: float,
                      rx: float, ry: float) -> Tuple[float, float]:
    """Body translation (x, y), m, nominal frame, that moves the CoG as far as
    tilting by (drx, dry) instead of (rx, ry) about ``pivot`` would:
    [R(d) (c - p) - R(applied) (c - p)]_xy."""
    if drx == rx and dry == ry:
        return 0.0, 0.0
    cx = p.cog[0] - float(pivot[0])
    cy = p.cog[1] - float(pivot[1])
    cz = p.cog[2] - float(pivot[2])
    out = [0.0, 0.0]
    for sign, ax, ay in ((1.0, drx, dry), (-1.0, rx, ry)):
        r = kinematics.rotation_xyz(ax, ay, 0.0)
        out[0] += sign * (r[0, 0] * cx + r[0, 1] * cy + r[0, 2] * cz)
        out[1] += sign * (r[1, 0] * cx + r[1, 1] * cy + r[1, 2] * cz)
    return out[0], out[1]


def _in_box(s: ControllerState) -> bool:
    rx_lo, rx_hi, ry_lo, ry_hi = s.params.comp_box(s.gp)
    return rx_lo <= s.comp_rx <= rx_hi and ry_lo <= s.comp_ry <= ry_hi


def _pose(s: ControllerState, feet: np.ndarray, stance: np.ndarray, R: np.ndarray, dt: float,
          posture_on: bool, box: bool = False):
    """Posture compensation + body-pose IK. Returns (targets, ik_ok, margin).

    box -- walking: keep the compensation inside ``comp_box`` (entered at the
           posture slew rate), so the swing legs keep their lift headroom.
           Standing still the compensation is limited only by the supporting
           legs (bisection back-off below).
    """
    p = s.params
    s.stance = stance
    rx0, ry0 = s.comp_rx, s.comp_ry          # tilt applied last tick
    shift_mode = p.overflow == "shift"
    if posture_on:
        # the footprint of the legs that can support (a parked, failed foot is no
        # support: counting it would pull the CoG back toward the failed corner)
        nominal = s.gp.support_neutral
        if s.shift_x != 0.0 or s.shift_y != 0.0:
            nominal = nominal.copy()
            nominal[:, 0] -= s.shift_x
            nominal[:, 1] -= s.shift_y
        e_x, e_y = posture.cog_error(p.pp, feet, stance, R, nominal, rx0, ry0, s.pivot)
        s.post, drx, dry, _ = posture.posture_update(p.pp, s.post, e_x, e_y, dt)
    else:
        drx, dry = s.post.comp_rx, s.post.comp_ry
    # The tilt applied: the posture output, inside the joint-limit box while
    # walking (ControllerParams.comp_box: every working leg keeps room to lift
    # its foot h), slewed at the posture rate limit (never a jump).
    trx, try_ = drx, dry
    if box:
        rx_lo, rx_hi, ry_lo, ry_hi = p.comp_box(s.gp)
        trx = min(rx_hi, max(rx_lo, trx))
        try_ = min(ry_hi, max(ry_lo, try_))
    step = p.pp.max_rate * dt
    crx = rx0 + max(-step, min(step, trx - rx0))
    cry = ry0 + max(-step, min(step, try_ - ry0))
    s.comp_rx, s.comp_ry = crx, cry
    if shift_mode:
        # what the tilt cannot do, a body shift does: the translation that puts
        # the CoG where the full tilt about the pivot would have put it
        s.shift_x, s.shift_y = _equivalent_shift(p, s.pivot, drx, dry, crx, cry)
    elif crx != drx or cry != dry:
        s.post = s.post._replace(comp_rx=crx, comp_ry=cry)      # no wind-up
    trans = (s.shift_x, s.shift_y, -s.crouch)
    if s.comp_rx != 0.0 or s.comp_ry != 0.0 or s.crouch != 0.0 or s.shift_x != 0.0 \
            or s.shift_y != 0.0:
        feet_cmd = _posed(s, feet, trans, s.comp_rx, s.comp_ry)
    else:
        feet_cmd = feet
    ik = kinematics.legs_ik(p.cfg, feet_cmd)
    ok = ik.reachable & ik.in_limits
    if (s.comp_rx != 0.0 or s.comp_ry != 0.0 or s.shift_x != 0.0 or s.shift_y != 0.0) \
            and not ok[stance].all():
        # A supporting leg cannot follow the compensation (rare inside the box):
        # back it off by bisection on a common scale, write it into the posture state.
        crx, cry = s.comp_rx, s.comp_ry
        sx, sy = s.shift_x, s.shift_y
        lo, hi = 0.0, 1.0
        best = None
        for _ in range(BACKOFF_ITERATIONS):
            k = 0.5 * (lo + hi)
            fk = _posed(s, feet, (k * sx, k * sy, trans[2]), k * crx, k * cry)
            ik_k = kinematics.legs_ik(p.cfg, fk)
            ok_k = ik_k.reachable & ik_k.in_limits
            if ok_k[stance].all():
                lo, best = k, (fk, ik_k, ok_k)
            else:
                hi = k
        if best is None:
            fk = _posed(s, feet, (0.0, 0.0, trans[2]), 0.0, 0.0)
            ik_k = kinematics.legs_ik(p.cfg, fk)
            best = (fk, ik_k, ik_k.reachable & ik_k.in_limits)
        feet_cmd, ik, ok = best
        s.comp_rx, s.comp_ry = lo * crx, lo * cry
        s.shift_x, s.shift_y = lo * sx, lo * sy
        s.post = s.post._replace(comp_rx=lo * s.post.comp_rx, comp_ry=lo * s.post.comp_ry)
    # A swing foot clamped at a joint limit only rises less; the fault that
    # matters is a supporting leg that cannot hold its foothold.
    ik_ok = bool(ok[stance].all())
    margin = stability.stability_margin(feet_cmd, stance, R, p.cog)
    return ik.angles, ik_ok, margin


def _posed(s: ControllerState, feet: np.ndarray, trans, rx: float, ry: float) -> np.ndarray:
    """The feet in the body frame after the body pose (``kinematics.body_pose_feet``).

    A parked (failed) foot hangs from the body, not from the ground: the body pose
    must not move it (it would be driven into its joint limits). During the
    five-leg transition's lift it blends from ground-fixed to body-fixed.
    """
    out = kinematics.body_pose_feet(feet, trans, rx=rx, ry=ry, pivot=s.pivot)
    if s.gp.kind == "five_leg":
        leg = s.gp.failed_leg
        w = s.park_blend if s.mode == FIVE_LEG_TRANSITION else 1.0
        if w > 0.0:
            out[leg] = (1.0 - w) * out[leg] + w * feet[leg]
    return out


def _begin_five_leg(s: ControllerState, leg: int) -> None:
    gp_new = s.params.gait_params(leg)
    s.trans_from = s.gs.feet.copy()
    if s.params.tp.enabled:
        # the failed leg leaves the foothold offsets: it starts its transition from
        # where it is (offsets included) and is parked without them
        s.trans_from[leg] = _touchdown_frozen(s, s.gs.feet)[leg]
        s.td.dz[leg] = 0.0
        s.td.offset[leg] = 0.0
    s.trans_to = gp_new.neutral.copy()
    s.gp = gp_new
    s.mode = FIVE_LEG_TRANSITION
    s.trans_stage = 0
    s.trans_t = 0.0
    s.park_blend = 0.0


def _five_leg_transition(s: ControllerState, dt: float):
    """Stage 0: all feet translate together (body shift); stage 1: lift the failed leg."""
    leg = s.gp.failed_leg
    s.trans_t += dt
    x = min(1.0, s.trans_t / SHIFT_TIME)
    k = x * x * (3.0 - 2.0 * x)
    a, b = s.trans_from, s.trans_to
    feet = a.copy()
    work = [i for i in range(6) if i != leg]
    shift = b[work[0]] - a[work[0]]
    stance = np.ones(6, bool)
    if s.trans_stage == 0:
        feet += shift * k
        if x >= 1.0:
            s.trans_stage, s.trans_t = 1, 0.0
    else:
        feet += shift
        feet[leg] = (a[leg] + shift) + (b[leg] - a[leg] - shift) * k
        stance[leg] = False
        s.park_blend = k       # while it lifts, the foot goes from ground- to body-fixed
        if x >= 1.0:
            s.gs = gait.init_gait(s.gp)
            s.mode = READY
            stance = gait.stance_mask(s.gp, s.gs)
            feet = s.gs.feet
    return feet, stance
