"""The controller's modes: a transition table, and what each mode does in a tick.

::

    disarmed --arm--> calibrating --calibrated--> standing_up --ramp_done--> ready
        ^                 | refused / sit                                   |  ^
        |                 v                                            walk |  | stopped
        +<----------- disarmed                                              v  |
        ^                                                                  walking
        +--ramp_done-- sitting <--sit (operator or supervisor SIT)-- standing_up/ready/
        ^                                                            walking/five_leg
        +---- disarm (operator or supervisor DISARM, from any mode: torque off at once)
    ready/walking --leg_failed--> five_leg_transition --reconfigured--> ready

* calibrating: the robot must stand still; ``attitude.start_gyro_calibration``
  runs; it stands up once the filter is ``calibrated and converged`` and a
  fresh joint read-back says where the legs are (``loop.require_joint_readback``;
  else fault ``readback``), or gives up after ``loop.calibration_timeout_s``
  (fault ``calibration``).
* standing_up: a joint-space ramp from the joint positions read back from the
  bus (``sample.joints``), or else from the last commanded pose (at boot: the
  sitting pose, or ``init_controller(q_initial=...)``), to the standing pose;
  smoothstep profile whose peak joint speed is ``loop.stand_joint_speed_dps``.
* ready: six feet on the neutral footholds, posture control active.
* walking: the gait runs with the (ramped) command twist; a zero / expired
  command or a supervisor HOLD ramps down, the feet return to the neutral
  footholds, and only then is the state ``ready`` again. Walking starts only
  once the compensation is inside its walking box (``body_pose.py``).
* sitting: finish the steps, relax the posture compensation, ramp the joints to
  the sitting pose (body at ``loop.sit_ride_height_mm``, ``sitting_pose``),
  then disarm (torque off).
* five_leg_transition: a leg marked failed (``Command(mode="fail_leg")`` or
  ``gait.failed_leg``) switches to the five-leg gait once the robot is ready:
  the body first shifts away from the failed leg with all six feet down, then
  the failed foot is lifted to its parked position, then ``ready``.

A new mode: a name in ``MODES``, its rows in ``TRANSITIONS`` (with an entry
action in ``ENTER`` if it needs one), and its tick in ``TICK``.

Every function here updates the controller state it is given in place and
returns fresh values (``Motion``).
"""
import math
from typing import TYPE_CHECKING, Callable, Dict, NamedTuple, Optional, Tuple

import numpy as np

from . import (attitude, body_pose, footholds, gait, kinematics, posture, stability, supervisor,
               touchdown)
from .commands import Command

if TYPE_CHECKING:     # annotations only: the controller imports this module
    from .controller import ControllerState, Sample

DISARMED, CALIBRATING, STANDING_UP, READY, WALKING, SITTING, FIVE_LEG_TRANSITION = (
    "disarmed", "calibrating", "standing_up", "ready", "walking", "sitting",
    "five_leg_transition")
MODES = (DISARMED, CALIBRATING, STANDING_UP, READY, WALKING, SITTING, FIVE_LEG_TRANSITION)
ON_FEET = (READY, WALKING, FIVE_LEG_TRANSITION)
STOOD = (STANDING_UP, READY, WALKING, FIVE_LEG_TRANSITION)   # torque on, not sitting down
ANY = "*"
CROUCH_RATE = 0.02      # m/s, body lowering / raising speed for a crouch
SIT_RATE = 0.06         # m/s, body lowering sitting in place (quick: joint motion lets feet slip)
SHIFT_TIME = 1.0        # s, five-leg transition: body shift, then leg lift (each)

#: (mode, event) -> next mode; ``ANY`` matches every mode. An event with no row for
#: the current mode changes nothing.
TRANSITIONS: Dict[Tuple[str, str], str] = {
    (ANY, "disarm"): DISARMED,
    (DISARMED, "arm"): CALIBRATING,
    (CALIBRATING, "calibrated"): STANDING_UP,
    (CALIBRATING, "refused"): DISARMED,
    (CALIBRATING, "sit"): DISARMED,      # not stood up yet: a sit must never stand it up
    (STANDING_UP, "ramp_done"): READY,
    (READY, "walk"): WALKING,
    (WALKING, "stopped"): READY,
    (READY, "leg_failed"): FIVE_LEG_TRANSITION,
    (WALKING, "leg_failed"): FIVE_LEG_TRANSITION,
    (FIVE_LEG_TRANSITION, "reconfigured"): READY,
    (SITTING, "ramp_done"): DISARMED,
}
TRANSITIONS.update({(m, "sit"): SITTING for m in STOOD})


Motion = body_pose.Motion      # what a mode's tick commands


class Ramp:
    """A smoothstep joint-space ramp (stand up, sit down)."""

    __slots__ = ("q0", "q1", "T", "t")

    def __init__(self, q: np.ndarray) -> None:
        self.q0 = np.array(q, float)
        self.q1 = self.q0.copy()
        self.T = 0.0            # s, 0: not started
        self.t = 0.0

    def start(self, q0: np.ndarray, q1: np.ndarray, speed: float) -> None:
        self.q0 = np.array(q0, float)
        self.q1 = np.array(q1, float)
        dq = float(np.max(np.abs(self.q1 - self.q0)))
        # smoothstep peaks at 1.5x the mean speed
        self.T = max(1.5 * dq / speed, 0.1)
        self.t = 0.0

    def advance(self, dt: float) -> Tuple[np.ndarray, bool]:
        self.t += dt
        x = min(1.0, self.t / self.T)
        k = x * x * (3.0 - 2.0 * x)
        return self.q0 + (self.q1 - self.q0) * k, x >= 1.0

    def copy(self) -> "Ramp":
        c = Ramp.__new__(Ramp)
        c.q0, c.q1, c.T, c.t = self.q0.copy(), self.q1.copy(), self.T, self.t
        return c


class FiveLegTransition:
    """Stage 0: all feet translate together (body shift); stage 1: lift the failed leg."""

    __slots__ = ("start", "end", "stage", "t", "blend")

    def __init__(self, start: np.ndarray, end: np.ndarray) -> None:
        self.start = start      # (6, 3) feet when it began
        self.end = end          # (6, 3) the five-leg gait's neutral footholds (+ park)
        self.stage = 0
        self.t = 0.0
        self.blend = 0.0        # failed foot: 0 follows the body pose (on the ground), 1 body-fixed

    def copy(self) -> "FiveLegTransition":
        c = FiveLegTransition(self.start.copy(), self.end.copy())
        c.stage, c.t, c.blend = self.stage, self.t, self.blend
        return c


def sitting_pose(cfg, feet_stand: np.ndarray) -> np.ndarray:
    """(6, 3) joint angles with the body at ``cfg.loop.sit_ride_height``.

    The feet keep their standing direction from the hip and move outward just
    as far as needed for the joints to reach (the femur cannot rise more than
    45 deg, so a low body needs the feet further out).
    """
    hips = cfg.geometry.hips
    base = np.array(feet_stand, float)
    d = base[:, :2] - hips[:, :2]
    best: Optional[np.ndarray] = None
    for k in range(0, 41):
        feet = base.copy()
        feet[:, :2] = hips[:, :2] + d * (1.0 + 0.025 * k)
        feet[:, 2] = -cfg.loop.sit_ride_height
        ik = kinematics.legs_ik(cfg, feet)
        if ik.all_ok:
            return ik.angles
        if best is None:
            best = ik.angles
    assert best is not None
    return best


# --------------------------------------------------------------------------- transitions

def _enter_calibrating(s: "ControllerState", leg: int) -> None:
    s.cal_t = 0.0
    s.readback_t = None
    attitude.start_gyro_calibration(s.att)


def _enter_standing_up(s: "ControllerState", leg: int) -> None:
    s.ramp.start(s.q_cmd, s.params.q_stand, s.params.cfg.loop.stand_joint_speed)


def _enter_sitting(s: "ControllerState", leg: int) -> None:
    s.ramp.T = 0.0
    s.sit_hold = None
    s.sit_pose = None


def _enter_ready_from_ramp(s: "ControllerState", leg: int) -> None:
    # the ramp ends on the plain standing pose: no compensation carried over
    # (e.g. from before an emergency disarm)
    s.gs = gait.init_gait(s.gp)
    s.td = touchdown.TouchdownState()
    s.post = posture.init_posture()
    s.pose = body_pose.NEUTRAL
    s.heading_ref = None


def _enter_five_leg(s: "ControllerState", leg: int) -> None:
    gp_new = s.params.gait_params(leg)
    start = s.gs.feet.copy()
    if s.params.cfg.touchdown.enabled or s.source_dz is not None:
        # the failed leg leaves the foothold offsets (the source's heights, touch-down's):
        # it starts its transition from where it is (offsets included) and is parked
        # without them; the working legs keep theirs (footholds.frozen, every tick)
        start[leg] = footholds.frozen(s, s.gs.feet)[leg]
        s.td.dz[leg] = 0.0
        s.td.offset[leg] = 0.0
    s.five = FiveLegTransition(start, gp_new.neutral.copy())
    s.gp = gp_new


#: entry actions, (new mode, event) -> f(state, leg)
ENTER: Dict[Tuple[str, str], Callable[..., None]] = {
    (CALIBRATING, "arm"): _enter_calibrating,
    (STANDING_UP, "calibrated"): _enter_standing_up,
    (SITTING, "sit"): _enter_sitting,
    (READY, "ramp_done"): _enter_ready_from_ramp,
    (FIVE_LEG_TRANSITION, "leg_failed"): _enter_five_leg,
}


def transition(s: "ControllerState", event: str, leg: int = -1) -> bool:
    """Apply ``event`` to ``s.mode`` through ``TRANSITIONS``; True if the mode changed."""
    new = TRANSITIONS.get((s.mode, event)) or TRANSITIONS.get((ANY, event))
    if new is None:
        return False
    s.mode = new
    enter = ENTER.get((new, event))
    if enter is not None:
        enter(s, leg)
    return True


def handle_request(s: "ControllerState", cmd: Command) -> None:
    """An operator's mode request (once per command object)."""
    m = cmd.mode
    if m == "arm":
        if not s.sup.latched:
            transition(s, "arm")
    elif m in ("disarm", "sit"):
        transition(s, m)
    elif m == "reset" and s.mode in (READY, DISARMED) and not cmd.moving:
        supervisor.clear_faults(s.sup)
        touchdown.clear_missing(s.td)      # a foot still without ground flags it again
    elif m == "fail_leg":
        s.sup.failed_leg = cmd.leg


def apply_decision(s: "ControllerState", dec: supervisor.Decision) -> None:
    """The supervisor's DISARM and SIT change the mode (HOLD / CROUCH act in the ticks)."""
    if dec.action >= supervisor.DISARM:
        transition(s, "disarm")
    elif dec.action >= supervisor.SIT and (s.mode in STOOD or s.mode == CALIBRATING):
        # calibrating: the (CALIBRATING, "sit") row disarms -- a fault latched
        # while the gyro is calibrated must never let the robot stand up
        transition(s, "sit")


# --------------------------------------------------------------------------- ticks

class TickInput(NamedTuple):
    """What every mode's tick gets."""
    sample: "Sample"
    twist: Tuple[float, float, float]   # commanded (vx, vy, wz) after the supervisor
    decision: supervisor.Decision
    rotation: np.ndarray      # (3, 3) estimated body -> world
    dt: float                 # s, clamped control period


def _disarmed(s: "ControllerState", ti: TickInput) -> Motion:
    if ti.sample.joints is not None:
        s.q_cmd = np.array(ti.sample.joints, float)
    return Motion(s.q_cmd, False)


def _calibrating(s: "ControllerState", ti: TickInput) -> Motion:
    smp = ti.sample
    loop = s.params.cfg.loop
    if smp.joints is not None:
        s.q_cmd = np.array(smp.joints, float)
        s.readback_t = smp.t
    targets = s.q_cmd
    s.cal_t += ti.dt
    att = s.att
    if att.calibrated and att.converged and not att.calibrating:
        sup = s.sup
        pending = [n for n, bad in (("battery", sup.battery_bad), ("imu", sup.imu_bad),
                                    ("bus", sup.bus_bad)) if bad > 0]
        if ti.decision.action != supervisor.NONE or pending or "slope" in ti.decision.faults:
            # a fault is active as the filter converges (a roof beyond the rated
            # pitch, a latched fault the SIT handling has not disarmed yet), or one is
            # building up (a low voltage not yet low for battery_ticks): no stand-up
            s.sup.latch("stand_up", "stand-up refused, faults active: %s"
                        % (", ".join(list(ti.decision.faults) + ["%s (pending)" % n
                                                                 for n in pending])
                           or ti.decision.name))
            transition(s, "refused")
        elif loop.require_joint_readback and (s.readback_t is None
                                            or smp.t - s.readback_t > loop.readback_max_age):
            # Without knowing where the legs are, the stand-up ramp would start
            # from a guess (the sitting pose): a robot left standing would drop.
            s.sup.latch("readback", "no joint read-back from the servos before "
                                    "standing up (loop.require_joint_readback)")
            transition(s, "refused")
        else:
            transition(s, "calibrated")
            return Motion(targets, True)
    elif s.cal_t > loop.calibration_timeout:
        s.sup.latch("calibration", "IMU not calibrated/converged after %.1f s" % s.cal_t)
        transition(s, "refused")
    return Motion(targets, False)


def _standing_up(s: "ControllerState", ti: TickInput) -> Motion:
    targets, done = s.ramp.advance(ti.dt)
    if done:
        transition(s, "ramp_done")
    return Motion(targets)


def _sitting(s: "ControllerState", ti: TickInput) -> Motion:
    p, dt = s.params, ti.dt
    # finish the steps first (not with a foot over an edge: the sit ramp starts
    # from where the legs are); no more probing, the offsets stay as they are
    touchdown.stop_search(s.td)
    if s.gs.active and not (p.cfg.touchdown.stop_on_missing and s.td.missing.any()):
        # the pose as it was while walking (the posture target, no longer boxed, would
        # tilt the body in during the last steps: joint motion, the feet slip)
        feet, stance = footholds.gait_step(s, 0.0, 0.0, 0.0, dt)
        feet = footholds.touchdown_frozen(s, feet)
        return body_pose.pose_stage(p, s, feet, stance, ti.rotation, dt, posture_on=False,
                                    park=_park(s), hold=True)
    elif s.sit_hold is None:
        # the gait has stopped: how to sit (once, so it cannot flip half way down)
        s.sit_hold = s.support.pitch > p.cfg.loop.sit_torque_off_max_pitch
        s.sit_pose = s.pose
        return Motion(None)
    elif s.sit_hold:
        return _sit_in_place(s, ti.rotation, dt)
    elif s.pose.moved:
        # relax the posture target; the body-pose stage slews tilt and shift after it
        posture.posture_relax(p.cfg.posture, s.post, dt)
        s.pose = s.pose._replace(crouch=max(0.0, s.pose.crouch - CROUCH_RATE * dt))
        feet, stance = footholds.frozen(s, s.gs.feet), gait.stance_mask(s.gp, s.gs)
    else:
        if s.ramp.T == 0.0:
            s.ramp.start(s.q_cmd, p.q_sit, p.cfg.loop.stand_joint_speed)
        targets, done = s.ramp.advance(dt)
        if done:
            transition(s, "ramp_done")
            return Motion(targets, False)
        return Motion(targets)
    return body_pose.pose_stage(p, s, feet, stance, ti.rotation, dt, posture_on=False,
                                park=_park(s))


def _sit_in_place(s: "ControllerState", R: np.ndarray, dt: float) -> Motion:
    """Sitting on a roof steeper than ``loop.sit_torque_off_max_pitch_deg``.

    The feet stay where they are and the torque stays on. With
    ``loop.sit_in_place_drop_mm`` 0 (default) nothing else moves either: the robot
    holds its stance. Above 0 the posture tilt is relaxed toward zero, with a body
    shift that keeps the CoG where the tilt had put it (``equivalent_shift``:
    relaxing the tilt alone would swing the CoG back downhill), and the body is
    lowered along the support normal (``BodyPose.crouch``) by up to that much --
    each step only if every supporting leg can follow it. Every joint motion on a
    steep roof lets the feet slip (the sim: ~15 mm per second of motion on 7/12,
    docs/method.md "Safe actions on a roof"), hence the default. Dropping the
    torque or pushing the feet out to the sitting pose slides the robot; only the
    operator's ``disarm`` (the emergency stop) turns the torque off.
    """
    p = s.params
    feet = footholds.frozen(s, s.gs.feet)
    stance = gait.stance_mask(s.gp, s.gs)
    park = _park(s)
    drop = p.cfg.loop.sit_in_place_drop
    pose = s.pose
    if drop > 0.0:
        start = s.sit_pose if s.sit_pose is not None else pose
        step = p.cfg.posture.max_rate * dt
        rx = pose.tilt_rx - max(-step, min(step, pose.tilt_rx))
        ry = pose.tilt_ry - max(-step, min(step, pose.tilt_ry))
        sx, sy = body_pose.equivalent_shift(p.cog, s.pivot, start.tilt_rx, start.tilt_ry, rx, ry)
        relaxed = pose.with_posture(rx, ry, start.shift_x + sx, start.shift_y + sy)
        target = min(start.crouch + drop,
                     max(0.0, -float(p.feet_stand[0, 2]) - p.cfg.loop.sit_ride_height))
        lowered = relaxed._replace(crouch=min(target, pose.crouch + SIT_RATE * dt))
        for trial in (lowered, relaxed, pose._replace(crouch=lowered.crouch)):
            if trial != pose and body_pose.holds(p, s, feet, stance, trial, park):
                s.pose = trial
                break
    feet_cmd = body_pose.posed_feet(feet, s.pose, s.pivot, s.gp, park)
    ik = kinematics.legs_ik(p.cfg, feet_cmd)
    s.stance = stance
    margin = stability.stability_margin(feet_cmd, stance, R, p.cog)
    return Motion(ik.angles, True, margin, bool((ik.reachable & ik.in_limits)[stance].all()))


def sat_in_place(s: "ControllerState") -> bool:
    """Sitting on a roof is finished: the steps are done and the stance is held, torque
    on (``_sit_in_place``); only a disarm ends it."""
    return s.mode == SITTING and s.sit_hold is True and not s.gs.active


def heading_hold(s: "ControllerState", vx: float, vy: float, wz: float) -> float:
    """Yaw rate that holds the heading while walking straight (no yaw rate commanded).

    The reference is the estimated yaw (gyro-integrated, or magnetometer) when
    a straight walk begins; any commanded yaw rate, or standing, releases it.
    Bumps and slips otherwise turn the robot (33 deg over 1 m on ``rough``) --
    on a roof a slow turn walks it off the side. Gain ``gait.heading_hold_gain``
    (1/s, 0 = off); the correction is limited to half the yaw-rate limit.
    """
    k = s.params.cfg.gait.heading_hold_gain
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


def _on_feet(s: "ControllerState", ti: TickInput) -> Motion:
    """ready / walking: the gait, the footholds, posture control."""
    p, dt = s.params, ti.dt
    vx, vy, wz = ti.twist
    dec = ti.decision
    # a newly marked failed leg: stop, then reconfigure
    if dec.five_leg >= 0 and s.gp.failed_leg != dec.five_leg:
        vx = vy = wz = 0.0
        if s.gp.failed_leg >= 0:
            # a second failed leg: no four-leg gait here, sit down
            s.sup.latch("legs", "legs %d and %d marked failed" % (s.gp.failed_leg,
                                                                 dec.five_leg))
        elif not s.gs.active:
            transition(s, "leg_failed", dec.five_leg)
    box = False
    if s.mode == FIVE_LEG_TRANSITION:
        feet, stance = _five_leg_feet(s, dt)
        feet = footholds.frozen(s, feet)
    else:
        wz = heading_hold(s, vx, vy, wz)
        want = vx != 0.0 or vy != 0.0 or wz != 0.0
        if s.mode == READY and want:
            # walking needs swing headroom: first bring the compensation into
            # its walking box (slewed), then start the gait
            if body_pose.in_box(p.comp_box(s.gp), s.pose):
                transition(s, "walk")
            else:
                vx = vy = wz = 0.0
        feet, stance = footholds.walk(s, vx, vy, wz, ti.sample.contacts, dt, ti.rotation)
        if s.mode == WALKING and not s.gs.active:
            transition(s, "stopped")
        box = want or s.gs.active
    drop = p.cfg.loop.crouch_drop
    target = drop if dec.action == supervisor.CROUCH else 0.0
    if target != s.pose.crouch:             # (rare: the crouch seldom moves)
        _crouch_toward(s, feet, stance, target, dt, box)
    # held (HOLD / CROUCH) and stopped: the pose stays as it is -- no tilt-in of the
    # standing compensation, no joint motion but the crouch (the feet would slip)
    held = dec.action >= supervisor.HOLD and not box
    return body_pose.pose_stage(p, s, feet, stance, ti.rotation, dt, posture_on=True, box=box,
                                park=_park(s), hold=held)


def _crouch_toward(s: "ControllerState", feet: np.ndarray, stance: np.ndarray, target: float,
                   dt: float, walking: bool) -> None:
    """Move the crouch (body lowered along the support normal, feet fixed) toward
    ``target`` at ``CROUCH_RATE``.

    Standing, the body is lowered only if every supporting leg can follow all the
    way down at the present tilt: lowering further would make the pose stage back
    the tilt off, which swings the CoG back downhill, and a crouch the legs stop
    after a fraction of a millimetre is joint motion for nothing (on a steep roof
    every joint motion lets the feet slip).
    """
    c = s.pose.crouch
    c_new = c + max(-CROUCH_RATE * dt, min(CROUCH_RATE * dt, target - c))
    if c_new == c:                          # (rare: _replace is slow, the crouch seldom moves)
        return
    if c_new > c and not walking and not body_pose.holds(
            s.params, s, feet, stance, s.pose._replace(crouch=target), _park(s)):
        return
    s.pose = s.pose._replace(crouch=c_new)


def _five_leg(s: "ControllerState", ti: TickInput) -> Motion:
    feet, stance = _five_leg_feet(s, ti.dt)
    feet = footholds.frozen(s, feet)
    return body_pose.pose_stage(s.params, s, feet, stance, ti.rotation, ti.dt,
                                posture_on=True, park=_park(s))


def _park(s: "ControllerState") -> float:
    """Blend of the parked failed foot (``body_pose.posed_feet``)."""
    return s.five.blend if s.mode == FIVE_LEG_TRANSITION and s.five is not None else 1.0


def _five_leg_feet(s: "ControllerState", dt: float) -> Tuple[np.ndarray, np.ndarray]:
    """Stage 0: all feet translate together (body shift); stage 1: lift the failed leg."""
    tr = s.five
    assert tr is not None, "five-leg transition without its plan"
    leg = s.gp.failed_leg
    tr.t += dt
    x = min(1.0, tr.t / SHIFT_TIME)
    k = x * x * (3.0 - 2.0 * x)
    a, b = tr.start, tr.end
    feet = a.copy()
    work = [i for i in range(6) if i != leg]
    shift = b[work[0]] - a[work[0]]
    stance = np.ones(6, bool)
    if tr.stage == 0:
        feet += shift * k
        if x >= 1.0:
            tr.stage, tr.t = 1, 0.0
    else:
        feet += shift
        feet[leg] = (a[leg] + shift) + (b[leg] - a[leg] - shift) * k
        stance[leg] = False
        tr.blend = k       # while it lifts, the foot goes from ground- to body-fixed
        if x >= 1.0:
            s.gs = gait.init_gait(s.gp)
            transition(s, "reconfigured")
            stance = gait.stance_mask(s.gp, s.gs)
            feet = s.gs.feet.copy()
    return feet, stance


#: mode -> its tick
TICK: Dict[str, Callable[..., Motion]] = {
    DISARMED: _disarmed,
    CALIBRATING: _calibrating,
    STANDING_UP: _standing_up,
    READY: _on_feet,
    WALKING: _on_feet,
    SITTING: _sitting,
    FIVE_LEG_TRANSITION: _five_leg,
}
