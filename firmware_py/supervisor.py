"""Safety supervisor: observations in, one decision out. Pure logic, no I/O.

Every tick the controller hands an ``Observation`` to ``supervise``; the answer
is a ``Decision`` whose ``action`` is the most severe of all active faults:

    NONE < HOLD < CROUCH < SIT < DISARM

* HOLD   -- walking is not allowed: the twist is forced to zero (the gait
            ramps down and stops on its neutral footholds); posture control
            keeps running.
* CROUCH -- HOLD, and the body is lowered by ``cfg.loop.crouch_drop``.
* SIT    -- stop, sit down, disarm.
* DISARM -- torque off at once.

Faults (name: trigger -> action, latched?)

    imu           N consecutive IMU read failures           -> SIT,    latched
    bus           N consecutive servo-bus write failures    -> HOLD,   latched
                  (not DISARM: the servos hold their last targets on their own; a
                  torque-off sent when the link comes back would drop the robot)
    tilt          body tilt against the support plane > tilt_sit, or the support
                  plane against gravity > slope_sit (slope.py) -> SIT,    latched
    tilt_high     body tilt against the support plane > tilt_crouch -> CROUCH, clears below
    slope         estimated roof pitch (filtered, ``rated_pitch_ticks``) > rated_pitch
                  (slope.py) -> only straight uphill
                  (the controller removes the twist's downhill part; standing,
                  uphill and along the contour go on; no stand-up), clears below
    slope_turn    a turn commanded on a roof pitch > rated_turn_pitch -> no turning (the
                  controller drops the commanded yaw rate; heading hold stays)
    slope_across  a walk commanded across a roof whose slope across the walking direction
                  (Observation.across, the sine, from the plane of the six footholds) >
                  rated_across_pitch (and the filtered roof pitch beyond it too) -> the
                  walk is refused (the robot stands; up and down the roof go on).
                  Both clear with the command; both ratings come from the envelope:
                  turning and walking across a steeper roof slide the robot down it
                  (docs/results.md "Envelope")
    slip          the body slides down the roof (slip.py: IMU against the gait's
                  twist, residual downhill travel > slip_distance(_still)) -> HOLD, latched
    margin        stability margin < margin_min, N ticks    -> HOLD,   latched
    ik            IK unreachable / joint limit, N ticks     -> HOLD,   latched
    battery       voltage < battery_low for N ticks         -> SIT,    latched
    command_timeout  a moving command has expired           -> HOLD,   clears with a fresh command
    battery_unknown  no voltage reading for N ticks         -> HOLD,   clears with a reading
    calibration   IMU not calibrated in time (controller)  -> DISARM, latched
    readback      no joint read-back before standing up     -> DISARM, latched
                  (controller, with loop.require_joint_readback)
    tracking      a leg's read-back far from its targets, N reads -> HOLD, latched
                  (controller, with a joint read-back on the feet: the robot service)
    stand_up      a fault active when calibration ends (controller)  -> DISARM, latched
    legs          a second leg marked failed (controller)  -> SIT,    latched
    foothold      a foot found no ground within touchdown.max_depth_mm -> HOLD, latched
                  (controller, with foot contact sensors; a roof edge, a hole)
    contacts      foot contact reads fail / a switch never opens   -> HOLD, latched
                  (controller, touchdown.fault_ticks)
    footholds     the foothold source gave heights that are not 6 finite values
                  (controller, footholds.py)                       -> HOLD, latched
    crease        the ground model felt a crease sharper than
                  ground_model.max_crease_deg ahead (footholds.py) -> HOLD, latched

A latched fault stays until ``clear_faults`` (the operator's "reset"
command); while latched its action holds. The tilt and margin checks run only
when the observation says the attitude is valid / the robot is on its feet.
``five_leg`` carries the leg marked failed (-1: none).
"""
import math
from typing import Dict, List, NamedTuple, Optional, Tuple

from .config import SupervisorConfig

NONE, HOLD, CROUCH, SIT, DISARM = 0, 1, 2, 3, 4
RATING_HYSTERESIS = math.radians(1.0)   # slope_turn / slope_across hold this far below
ACTION_NAMES = ("none", "hold", "crouch", "sit", "disarm")
FAULT_ACTION = {
    "imu": SIT, "bus": HOLD, "tilt": SIT, "tilt_high": CROUCH, "margin": HOLD,
    "ik": HOLD, "battery": SIT, "command_timeout": HOLD, "calibration": DISARM,
    "battery_unknown": HOLD,
    "readback": DISARM,
    "stand_up": DISARM,
    "tracking": HOLD,
    "legs": SIT,
    "foothold": HOLD,
    "contacts": HOLD,
    "footholds": HOLD,
    "crease": HOLD,
    "slope": NONE,         # the controller keeps only the uphill walk, no turning (slope.py)
    "slope_turn": NONE,    # ... drops the commanded yaw rate
    "slope_across": NONE,  # ... refuses a walk off the fall line
    "slip": HOLD,
}


class Observation(NamedTuple):
    imu_ok: bool = True
    bus_ok: bool = True
    attitude_valid: bool = False        # tilt is meaningful (filter initialised/converged)
    pitch: float = 0.0                  # rad (rx), body vs gravity (telemetry only)
    roll: float = 0.0                   # rad (ry)
    support_tilt: float = 0.0           # rad, body vs the support plane (slope.py)
    slope: float = 0.0                  # rad, support plane vs gravity: the roof pitch
    sliding: bool = False               # slip.py: the residual downhill travel is too far
    slip: float = 0.0                   # m, that travel (the fault's reason)
    on_feet: bool = False               # standing or walking: margin and IK are meaningful
    margin: float = float("inf")        # m, stability margin
    ik_ok: bool = True
    voltage: Optional[float] = None     # V
    command_expired: bool = False       # a moving command has expired
    failed_leg: int = -1
    turning: bool = False               # the command turns (a yaw rate)
    across: float = 0.0                 # sine of the roof's slope across the commanded walk


class Decision(NamedTuple):
    action: int
    faults: Tuple[str, ...]             # active faults (latched and transient), sorted
    latched: Tuple[str, ...]
    five_leg: int = -1

    @property
    def name(self) -> str:
        return ACTION_NAMES[self.action]

    @property
    def allows_walking(self) -> bool:
        return self.action == NONE


class SupervisorState:
    """Counters and latched faults (mutable, updated in place)."""

    __slots__ = ("latched", "imu_bad", "bus_bad", "margin_bad", "ik_bad", "battery_bad",
                 "battery_unknown",
                 "failed_leg", "roof_pitch", "refusing")

    def __init__(self, failed_leg: int = -1):
        self.latched: Dict[str, str] = {}
        self.imu_bad = self.bus_bad = self.margin_bad = self.ik_bad = self.battery_bad = 0
        self.battery_unknown = 0
        self.failed_leg = failed_leg
        self.roof_pitch: Optional[float] = None   # rad, the filtered roof pitch (ratings)
        self.refusing: Tuple[bool, bool] = (False, False)   # slope_turn, slope_across on

    def latch(self, name: str, reason: str) -> None:
        if name not in self.latched:
            self.latched[name] = reason

    def copy(self) -> "SupervisorState":
        c = SupervisorState(self.failed_leg)
        for k in self.__slots__:
            setattr(c, k, getattr(self, k))
        c.latched = dict(self.latched)
        return c


def init_supervisor(failed_leg: int = -1) -> SupervisorState:
    return SupervisorState(failed_leg)


def clear_faults(state: SupervisorState) -> None:
    """Operator reset: forget the latched faults (the failed leg stays marked).

    The consecutive-failure counters are kept: a fault that is still present
    latches again at once, so resending "reset" cannot keep a dead IMU or bus
    from ever latching.
    """
    state.latched.clear()


def _battery(p: SupervisorConfig, s: SupervisorState, voltage: Optional[float]) -> bool:
    """Count low readings (latch ``battery``); True while no reading has come for
    ``battery_unknown_ticks`` (the low-battery protection would be off)."""
    if voltage is None:
        s.battery_unknown += 1
        return s.battery_unknown >= p.battery_unknown_ticks
    s.battery_unknown = 0
    s.battery_bad = s.battery_bad + 1 if voltage < p.battery_low else 0
    if s.battery_bad >= p.battery_ticks:
        s.latch("battery", "battery %.2f V < %.2f V" % (voltage, p.battery_low))
    return False


def _tilt(p: SupervisorConfig, s: SupervisorState, obs: Observation,
          transient: List[str]) -> None:
    """Tipping against the support plane; the roof pitch against the rating."""
    tilt = obs.support_tilt
    if tilt > p.tilt_sit:
        s.latch("tilt", "body tilted %.1f deg against its feet > %.1f"
                % (math.degrees(tilt), math.degrees(p.tilt_sit)))
    elif obs.slope > p.slope_sit:
        s.latch("tilt", "support plane %.1f deg against gravity > %.1f: tipping or falling"
                % (math.degrees(obs.slope), math.degrees(p.slope_sit)))
    elif tilt > p.tilt_crouch:
        transient.append("tilt_high")
    roof = _roof_pitch(p, s, obs)
    if roof > p.rated_pitch:
        transient.append("slope")
    # The turning rating needs the support plane steep now as well (over a crest the
    # filtered pitch still reads the face behind); the traversing one the filtered pitch
    # and the slope across the walk (the six footholds' plane, from the controller). Once
    # on, each holds while its command stands and within RATING_HYSTERESIS below its
    # rating (near the rating the noise let a refused turn on 1/12 go on in bursts: 25 mm
    # of slide in one full turn).
    steep = min(roof, obs.slope)
    turn, cross = s.refusing
    t_lim, a_lim = p.rated_turn_pitch, p.rated_across_pitch
    turn = obs.turning and (steep > t_lim or turn and roof > t_lim - RATING_HYSTERESIS)
    k = obs.across                        # (the footholds' plane: slope.across)
    cross = k > 0.0 and roof > a_lim and (k > math.sin(a_lim) or
                                          cross and k > math.sin(a_lim - RATING_HYSTERESIS))
    s.refusing = (turn, cross)
    if turn:
        transient.append("slope_turn")
    if cross:
        transient.append("slope_across")   # the roof's slope across the walking direction


def _roof_pitch(p: SupervisorConfig, s: SupervisorState, obs: Observation) -> float:
    """The roof pitch the ratings are checked against: the support plane's pitch through
    a first-order filter of ``rated_pitch_ticks`` ticks while on the feet (walking rocks
    the body +-2 deg at the step rate: on 7/12, 30.3 deg, the raw value crossed the
    32 deg rating while walking straight up), the raw value off the feet (standing up is
    refused at once)."""
    if s.roof_pitch is None or not obs.on_feet:
        s.roof_pitch = obs.slope
    else:
        s.roof_pitch += (obs.slope - s.roof_pitch) / p.rated_pitch_ticks
    return s.roof_pitch


def supervise(p: SupervisorConfig, s: SupervisorState, obs: Observation) -> Decision:
    """The decision for this tick; counters and latched faults are updated in ``s``."""
    transient: List[str] = []
    s.imu_bad = 0 if obs.imu_ok else s.imu_bad + 1
    if s.imu_bad >= p.imu_fault_ticks:
        s.latch("imu", "%d consecutive IMU failures" % s.imu_bad)
    s.bus_bad = 0 if obs.bus_ok else s.bus_bad + 1
    if s.bus_bad >= p.bus_fault_ticks:
        s.latch("bus", "%d consecutive servo-bus failures" % s.bus_bad)
    if obs.attitude_valid:
        _tilt(p, s, obs, transient)
    if obs.sliding:
        s.latch("slip", "sliding down the roof: %.0f mm of downhill travel the gait does not "
                "explain (slip.py)" % (obs.slip * 1e3))
    if obs.on_feet:
        s.margin_bad = s.margin_bad + 1 if obs.margin < p.margin_min else 0
        if s.margin_bad >= p.margin_ticks:
            s.latch("margin", "stability margin %.1f mm < %.1f for %d ticks"
                    % (obs.margin * 1e3, p.margin_min * 1e3, s.margin_bad))
        s.ik_bad = 0 if obs.ik_ok else s.ik_bad + 1
        if s.ik_bad >= p.ik_fault_ticks:
            s.latch("ik", "IK unreachable or at a joint limit for %d ticks" % s.ik_bad)
    else:
        s.margin_bad = s.ik_bad = 0
    if _battery(p, s, obs.voltage):
        transient.append("battery_unknown")
    if obs.command_expired:
        transient.append("command_timeout")
    if obs.failed_leg >= 0:
        s.failed_leg = obs.failed_leg
    action = NONE
    for name in s.latched:
        action = max(action, FAULT_ACTION.get(name, SIT))
    for name in transient:
        action = max(action, FAULT_ACTION[name])
    latched = tuple(sorted(s.latched))
    faults = tuple(sorted(set(latched) | set(transient)))
    return Decision(action=action, faults=faults, latched=latched, five_leg=s.failed_leg)
