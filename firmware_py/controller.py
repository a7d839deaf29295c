"""The controller tick: ``step(state, sample, command, dt) -> TickOutput``.

One tick is a short sequence of stages, in the order of the paper's method:

1. **estimate**  (``estimate.py``)  the attitude from the IMU (Mahony filter); then
   ``_track``: joints read back on the feet against the targets (fault ``tracking``);
2. **command**   (``_command``)     the operator's mode request and twist (with its ttl);
3. **supervise** (``_supervise``, ``supervisor.py``) faults -> hold / crouch / sit /
   disarm, applied to the mode through the transition table;
4. **mode**      (``modes.py``)     the current mode's tick, which for a robot on its
   feet runs
5. **footholds** (``footholds.py``) the gait (eq. 13-19) and the ground under the feet
   (a ``FootholdSource``; touch-down with foot contact sensors), and
6. **body pose** (``body_pose.py``) the posture compensation (eq. 10-12) as one
   ``BodyPose``, its limits, and the body-pose IK for the 18 joints (eq. 4-9);
7. **output**    a frozen ``TickOutput`` (targets, torque, telemetry).

No I/O: ``firmware_py/service/loop.py`` reads the HAL into a ``Sample`` and
writes the targets; replay and tests call ``step`` directly. Deterministic: the
same states, samples, commands and dts give the same outputs.

State convention (the same for every stage and every part of the controller)
---------------------------------------------------------------------------
The state of a tick is one mutable ``ControllerState``; it holds one mutable
state object per part (``AttitudeState``, ``SupervisorState``, ``GaitState``,
``TouchdownState``, ``PostureState``, the mode's ``Ramp`` / ``FiveLegTransition``)
and immutable values (``BodyPose``, ``Decision``, the last ``Command``). A
stage, and every update function of a part, **changes the state it is given in
place and returns only values the caller may keep** -- fresh objects, or arrays
nobody writes to again (the joint targets are kept as ``q_cmd`` and replaced,
never modified, each tick) -- never a mutable reference into the state.
``step`` returns a ``TickOutput``, a NamedTuple whose arrays are read-only.
Take ``state.copy()`` first if you need the state before a tick
(``tests/test_state_convention.py`` checks all of this).

Where things go: a new source of foothold heights implements
``footholds.FootholdSource`` and is passed to ``init_controller(footholds=...)``;
a new body-pose contribution is a field of ``body_pose.BodyPose`` (composed in
``translation`` / ``rotation``); a new mode is a name, rows of
``modes.TRANSITIONS`` and a tick in ``modes.TICK``.

Targets: (6, 3) model joint angles, rad, always finite and inside the joint
limits. ``TickOutput.torque`` says whether the servos should be powered (False
in disarmed / calibrating).
"""
import math
from typing import Any, NamedTuple, Optional, Tuple

import numpy as np

from . import attitude, body_pose, footholds, gait, kinematics, modes, posture, slip, slope
from . import ground_model, supervisor, touchdown
from .commands import Command
from .estimate import Estimate, estimate
from .fuzzy import FuzzyGainScheduler
from .masks import any_set
from .modes import (CALIBRATING, DISARMED, FIVE_LEG_TRANSITION, MODES, ON_FEET,  # noqa: F401
                    READY, SITTING, STANDING_UP, WALKING, sitting_pose)

MAX_DT_PERIODS = 2.0    # a tick never advances ramps/slews by more than this many periods


class Sample(NamedTuple):
    """What the loop read from the HAL this tick."""
    t: float                                   # HAL clock time, s
    imu: Any = None                            # hal.ImuSample, or None (read failed)
    bus_ok: bool = True                        # the previous servo write succeeded
    joints: Optional[np.ndarray] = None        # (6, 3) read-back joint angles, or None
    voltage: Optional[float] = None            # V, or None
    contacts: Optional[np.ndarray] = None      # (6,) bool foot contacts, or None (no sensors)


class TickOutput(NamedTuple):
    """What one tick produced (immutable; arrays read-only). Telemetry and replay read
    these fields; ``as_dict`` is the log record."""
    t: float                        # s, the sample's HAL time
    dt: float                       # s, the (clamped) control period used
    state: str                      # mode after the tick
    torque: bool                    # servos powered
    targets: np.ndarray             # (6, 3) joint angles, rad
    phase: float                    # gait phase, 0..1
    gait_active: bool
    stance: np.ndarray              # (6,) bool, the supporting legs of the last pose tick
    twist: Tuple[float, float, float]   # (vx, vy, wz) the gait runs (ramped)
    comp_rx: float                  # rad, body-pose tilt (posture compensation)
    comp_ry: float
    crouch: float                   # m
    shift: Tuple[float, float]      # m, body-pose shift (overflow)
    margin: float                   # m, stability margin of the commanded stance
    ik_ok: bool
    pitch: float                    # rad, estimated
    roll: float
    action: str                     # supervisor action name
    faults: Tuple[str, ...]         # active faults (latched and transient), sorted
    failed_leg: int
    calibrated: bool                # attitude filter
    converged: bool
    heading_ref: Optional[float]    # rad, heading hold reference (None: released)
    frozen: bool                    # bus down: everything held
    foot_dz: Optional[np.ndarray]   # (6,) m, touch-down height offsets (None: disabled)

    def as_dict(self) -> dict:
        """The fields as a dict (the telemetry log record; arrays stay arrays)."""
        return self._asdict()


class ControllerParams:
    """What is derived from the config once (read-only; shared by copies of a state).

    Settings are read from ``cfg`` where they are used; this holds only what
    is computed from them: the standing and sitting poses, the fuzzy tables,
    the compensation boxes and the gait.
    """

    def __init__(self, cfg) -> None:
        self.cfg = cfg
        self.scheduler = FuzzyGainScheduler(cfg.posture)     # tables 2-3
        self.cog: Tuple[float, float, float] = tuple(  # type: ignore[assignment]
            float(v) for v in cfg.mass.cog_offset)
        self.q_stand = kinematics.standing_joint_angles(cfg)
        self.feet_stand = kinematics.standing_feet(cfg)
        height = cfg.gait.stance_height
        if height > 0.0:
            self.feet_stand[:, 2] = -height
            ik = kinematics.legs_ik(cfg, self.feet_stand)
            if not ik.all_ok:
                raise ValueError("gait.stance_height_mm: %.1f mm cannot be reached by the legs "
                                 "at the standing foot radius" % (height * 1e3))
            self.q_stand = ik.angles
        self.q_sit = sitting_pose(cfg, self.feet_stand)
        self.comp_box = body_pose.CompensationBoxes(cfg)
        self.gp = self.gait_params(cfg.gait.failed_leg)
        self.comp_box(self.gp)

    def gait_params(self, failed_leg: int) -> gait.GaitParams:
        kind = "five_leg" if failed_leg >= 0 else None
        return gait.GaitParams.from_config(self.cfg, kind=kind, failed_leg=failed_leg,
                                           neutral=self.feet_stand)


class ControllerState:
    """Mutable controller state (see the module docstring for the convention)."""

    __slots__ = ("params", "mode", "t", "ticks",
                 "att", "imu_t", "imu_fresh_t",                  # estimate
                 "last_cmd",                                     # command
                 "sup", "decision",                              # supervise
                 "cal_t", "readback_t", "ramp", "five",          # modes
                 "gp", "gs", "td", "footholds", "source_dz",     # footholds
                 "heading_ref",
                 "post", "pose", "pivot", "stance",              # body pose
                 "margin", "ik_ok", "q_cmd",                     # output
                 "track_bad",                                    # read-back tracking
                 "support", "sit_hold", "sit_pose",              # slope.py, sitting
                 "slip")                                         # slip.py

    def __init__(self, params: ControllerParams, q_initial: Optional[np.ndarray] = None,
                 source: Optional[footholds.FootholdSource] = None):
        p = params
        self.params = p
        self.mode = DISARMED
        self.t = 0.0
        self.ticks = 0
        self.att = attitude.init_attitude()
        self.imu_t: Optional[float] = None      # time stamp of the last IMU sample used
        self.imu_fresh_t = 0.0                   # loop time when a new IMU sample last came
        self.last_cmd: Optional[Command] = None
        self.sup = supervisor.init_supervisor(p.gp.failed_leg)
        self.decision = supervisor.Decision(supervisor.NONE, (), (), p.gp.failed_leg)
        self.cal_t = 0.0
        self.readback_t: Optional[float] = None  # last joint read-back while calibrating
        # last commanded pose; with no read-back at boot the robot is assumed sat down
        self.q_cmd = np.array(p.q_sit if q_initial is None else q_initial, float)
        self.ramp = modes.Ramp(self.q_cmd)
        self.five: Optional[modes.FiveLegTransition] = None
        self.gp = p.gp
        self.gs = gait.init_gait(p.gp)
        self.td = touchdown.TouchdownState()     # foothold height offsets (touchdown.py)
        self.footholds = _default_source(p.cfg) if source is None else source
        self.source_dz: Optional[np.ndarray] = None   # the source's last heights applied
        self.heading_ref: Optional[float] = None
        self.post = posture.init_posture()
        self.pose = body_pose.NEUTRAL
        self.pivot = posture.posture_pivot(p.cfg.posture, self.gp.neutral)
        self.pivot.flags.writeable = False       # shared by copies: never changed
        self.stance = np.ones(6, bool)
        self.margin = float("inf")
        self.ik_ok = True
        self.track_bad = np.zeros(6, int)        # consecutive off-target read-backs per leg
        self.support = slope.LEVEL               # last tick's support plane (slope.py)
        self.sit_hold: Optional[bool] = None     # sitting: in place, torque kept (modes.py)
        self.sit_pose: Optional[body_pose.BodyPose] = None   # ... from this pose
        self.slip = slip.SlipState()

    #: the slots that hold mutable objects (each has ``copy()``); every other slot holds
    #: an immutable value or the shared, read-only params (tests/test_state_convention.py)
    MUTABLE = ("att", "sup", "ramp", "five", "gs", "td", "footholds", "source_dz", "post",
               "stance", "q_cmd", "track_bad", "slip")

    def copy(self) -> "ControllerState":
        """An independent copy (the params are shared: they are read-only)."""
        c = ControllerState.__new__(ControllerState)
        for k in self.__slots__:
            v = getattr(self, k)
            if k in self.MUTABLE and v is not None:
                v = v.copy()
            setattr(c, k, v)
        return c


def _default_source(cfg) -> footholds.FootholdSource:
    """The config's foothold source: the ground model where it is enabled (it needs
    foot contact sensors), else the plane gait."""
    if cfg.ground_model.enabled:
        return ground_model.GroundFootholds(cfg.ground_model)
    return footholds.PLANE


def init_controller(cfg, controller: Optional[str] = None, swing: Optional[str] = None,
                    gait_kind: Optional[str] = None, q_initial: Optional[np.ndarray] = None,
                    footholds: Optional[footholds.FootholdSource] = None) -> ControllerState:
    """A disarmed controller. ``controller`` / ``swing`` / ``gait_kind`` override the
    config's ``posture.controller`` / ``gait.swing`` / ``gait.type`` (an experiment's
    arm); ``footholds`` is the foothold source (default: the plane gait)."""
    cfg = cfg.with_arm(controller=controller, swing=swing, gait=gait_kind)
    return ControllerState(ControllerParams(cfg), q_initial, footholds)


def _command(s: ControllerState, command: Optional[Command],
             t: float) -> Tuple[float, float, float, bool]:
    """Command stage: a mode request once per command object; the twist expires.
    Returns (vx, vy, wz, expired)."""
    if command is not None and command is not s.last_cmd:
        s.last_cmd = command
        if command.mode is not None:
            modes.handle_request(s, command)
    cmd = s.last_cmd
    if cmd is None or not cmd.moving:
        return 0.0, 0.0, 0.0, False
    loop = s.params.cfg.loop
    if cmd.expired(t, loop.command_ttl, loop.command_ttl_max):
        return 0.0, 0.0, 0.0, True
    return cmd.vx, cmd.vy, cmd.yaw_rate, False


def _support(s: ControllerState, up) -> Tuple[slope.Support, slope.Support]:
    """The support plane (``slope.py``) of last tick's stance feet and body pose, and the
    plane of all six footholds (where each foot stands or, swinging, will stand: the
    traversing rating's, ``slope.across``); off the feet the body is parallel to both.
    ``up``: the world's z in the body frame (``R[2]``).

    Over a crease the stance tripod's plane (two feet on one face, one on the other)
    turns sideways by 25-30 deg (the paper's ridge, ridge-30/0): a straight walk read as
    a walk across. The six footholds are symmetric left and right: their plane keeps
    the fall line of the roof under the body."""
    if s.mode in (DISARMED, CALIBRATING, STANDING_UP):
        level = slope.support(up, slope.E_Z, 0.0, 0.0)
        return level, level
    n = n6 = slope.E_Z    # the plane gait: every foot on the nominal plane
    if s.source_dz is not None or s.params.cfg.touchdown.enabled:
        feet = footholds.frozen(s, s.gs.feet)
        n = slope.support_normal(feet, s.stance)
        ground = np.array(feet, float)
        swing = ~s.stance
        if any_set(swing):       # a swinging foot's ground: its offsets, not the lift
            z = s.gp.neutral[:, 2].copy()
            if s.params.cfg.touchdown.enabled:
                z += s.td.dz
            if s.source_dz is not None:
                z += s.source_dz
            ground[swing, 2] = z[swing]
        n6 = slope.support_normal(ground, s.gp.walking_legs)
    rx, ry = s.pose.tilt_rx, s.pose.tilt_ry
    return slope.support(up, n, rx, ry), slope.support(up, n6, rx, ry)


def _supervise(s: ControllerState, est: Estimate, sample: Sample,
               expired: bool, vx: float, vy: float, wz: float) -> supervisor.Decision:
    """Supervise stage (margin and IK flags are from the previous tick); (vx, vy, wz) the
    command, for the turning and traversing ratings."""
    mode = s.mode
    rows = est.rotation.tolist()
    sup, footplane = _support(s, rows[2])
    s.support = sup
    on_feet = mode in ON_FEET
    slid = False
    if on_feet and est.valid:
        imu = sample.imu
        gs, sl = s.gs, s.slip
        moving = gs.active or s.pose != sl.pose
        sl.pose = s.pose
        slid = slip.update(s.params.cfg.supervisor, sl, None if imu is None else imu.accel,
                           rows, gs.vx, gs.vy, moving, sup.fall_line, s.params.cfg.dt)
    elif s.slip.active:
        slip.reset(s.slip)
    # positional, in the field order of Observation (cheaper than keywords, every tick):
    # imu_ok, bus_ok, attitude_valid, pitch, roll, support_tilt, slope, sliding, slip,
    # on_feet, margin, ik_ok, voltage, command_expired, failed_leg, turning, across
    across = 0.0
    if vx != 0.0 or vy != 0.0:   # the sine of the roof's slope across the walking direction
        across = math.sin(footplane.pitch) * slope.across(footplane, vx, vy)
    obs = supervisor.Observation(
        est.imu_ok, sample.bus_ok, est.valid, est.pitch, est.roll, sup.tilt, sup.pitch, slid,
        s.slip.dist, on_feet, s.margin, s.ik_ok, sample.voltage,
        expired and mode == WALKING, -1, wz != 0.0, across)
    dec = supervisor.supervise(s.params.cfg.supervisor, s.sup, obs)
    s.decision = dec
    modes.apply_decision(s, dec)
    return dec


def _track(s: ControllerState, joints: np.ndarray) -> None:
    """Tracking check: joints read back on the feet against the last targets. A leg
    off by more than ``supervisor.tracking_tol_deg`` in ``tracking_reads`` more
    read-backs than it was on target (a leaky count) latches ``tracking`` (its servos
    ignore their frames, or are stalled)."""
    p = s.params.cfg.supervisor
    q = np.asarray(joints, float)
    if q.shape != (6, 3) or not np.all(np.isfinite(q)):
        return
    err = np.max(np.abs(q - s.q_cmd), axis=1)
    if s.gp.failed_leg >= 0:
        err[s.gp.failed_leg] = 0.0          # a parked failed leg is not tracked
    bad = err > p.tracking_tol
    # leaky count: a leg on its trajectory part of the time (a dead leg crossing
    # its moving target) still adds up; a good read takes one bad one back
    s.track_bad = np.where(bad, s.track_bad + 1, np.maximum(s.track_bad - 1, 0))
    for leg in np.flatnonzero(s.track_bad >= p.tracking_reads):
        s.sup.latch("tracking", "leg %d read back %.0f deg from its targets in %d reads: its "
                    "servos ignore their frames or are stalled"
                    % (leg, math.degrees(err[leg]), s.track_bad[leg]))


def _read_only(a: np.ndarray) -> np.ndarray:
    a.flags.writeable = False
    return a


def step(state: ControllerState, sample: Sample, command: Optional[Command],
         dt: float) -> TickOutput:
    """One controller tick (see the module docstring); ``state`` is updated in place."""
    s = state
    cfg = s.params.cfg
    if not (dt >= 0.0 and math.isfinite(dt)):
        dt = 0.0
    # A stalled tick (an overrun, a blocking I/O retry) must not make the ramps
    # and slews jump: time beyond MAX_DT_PERIODS control periods is not made up.
    # (The attitude filter integrates the IMU's own sample interval.)
    dt_loop = dt
    dt = min(dt, MAX_DT_PERIODS * cfg.dt)
    s.t = sample.t
    s.ticks += 1

    est = estimate(s, sample.imu, sample.t, dt_loop)
    if sample.joints is not None and s.mode in ON_FEET:
        _track(s, sample.joints)
    vx, vy, wz, expired = _command(s, command, sample.t)
    dec = _supervise(s, est, sample, expired, vx, vy, wz)
    if dec.action != supervisor.NONE:
        vx = vy = wz = 0.0
    elif "slope" in dec.faults:
        # beyond the rated pitch: only straight uphill, no turning (slope.uphill_only)
        vx, vy = slope.uphill_only(s.support, vx, vy)
        wz = 0.0
    else:
        # beyond the turning / traversing ratings: no turn; no walk off the fall line
        if "slope_turn" in dec.faults:
            wz = 0.0
        if "slope_across" in dec.faults:
            vx = vy = 0.0

    # Bus down (the last write failed): hold everything -- targets, gait phase,
    # ramps -- until it is back. The servos keep their last targets on their own;
    # advancing the gait or a ramp meanwhile would make the first write after a
    # reconnect jump. The supervisor still counts the failures ("bus": HOLD).
    frozen = not sample.bus_ok and s.mode not in (DISARMED, CALIBRATING)
    if frozen:
        motion = modes.Motion(s.q_cmd, True, s.margin, s.ik_ok)
    else:
        motion = modes.TICK[s.mode](s, modes.TickInput(sample, (vx, vy, wz), dec,
                                                       est.rotation, dt))
    targets = s.q_cmd if motion.targets is None else motion.targets
    s.q_cmd = targets
    s.margin = motion.margin
    s.ik_ok = motion.ik_ok

    gs, pose, att = s.gs, s.pose, s.att
    faults = dec.faults if len(s.sup.latched) == len(dec.latched) \
        else tuple(sorted(set(dec.faults) | set(s.sup.latched)))
    targets.flags.writeable = False          # (kept as q_cmd: replaced, never modified)
    stance = s.stance.copy()
    stance.flags.writeable = False
    # positional, in the field order of TickOutput (4x cheaper than keywords, every tick)
    return TickOutput(
        sample.t, dt, s.mode, motion.torque, targets,                         # t .. targets
        gs.phase, gs.active, stance, (gs.vx, gs.vy, gs.wz),                   # .. twist
        pose.tilt_rx, pose.tilt_ry, pose.crouch, (pose.shift_x, pose.shift_y),    # body pose
        motion.margin, motion.ik_ok, est.pitch, est.roll,                     # margin .. roll
        dec.name, faults, s.gp.failed_leg, att.calibrated, att.converged,     # .. converged
        s.heading_ref, frozen,
        _read_only(s.td.dz.copy()) if cfg.touchdown.enabled else None)        # foot_dz
