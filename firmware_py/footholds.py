"""Footholds: where each foot goes this tick (the gait, eq. 13-19, and the ground under it).

The footholds stage runs the gait (``gait.step``: tripod / wave / ripple /
five-leg, Bezier or semicircle swing) and then adjusts the foot heights with
what the robot knows about the ground:

1. a ``FootholdSource`` -- the seam for *evidence* of the ground under the
   feet. It answers, after every gait step, a height offset per foot along the
   body z axis (or ``None``: the gait's plane). ``PLANE`` (the default) is the
   plane gait of the paper: every foot on one plane parallel to the body. The
   simulator's ground truth is one implementation (``tools/foothold_oracle.py``,
   a diagnostic); the ground model (``ground_model.py``) is another, a source that
   *expects*: its heights are where touch-down flies each swing, and it is shown the
   feet after touch-down (``observe``). A source gets a
   ``FootholdQuery`` (the gait's feet, the stance mask, the gait, the body pose
   applied last tick, the posture pivot, dt) and keeps its own state.
2. touch-down detection with foot contact sensors (``touchdown.py``, with
   ``touchdown.enabled``): each foot finds the ground at the end of its swing
   (lowered until contact, the gait paused meanwhile) and keeps that height
   offset; a foot that finds no ground stops the walk (fault ``foothold``).

Functions here update the controller state they are given in place (gait
state, touch-down state, latched faults) and return fresh arrays.
"""
import math
from typing import TYPE_CHECKING, NamedTuple, Optional, Tuple

import numpy as np

from . import attitude, gait, kinematics, touchdown
from .body_pose import BodyPose
from .masks import all_set, any_set

if TYPE_CHECKING:     # annotations only: the controller imports this module
    from .controller import ControllerState


class FootholdQuery(NamedTuple):
    """What a foothold source is told after each gait step."""
    feet: np.ndarray          # (6, 3) the gait's foot targets, nominal body frame
    stance: np.ndarray        # (6,) bool, the gait's stance legs
    gait: gait.GaitParams
    pose: BodyPose            # the body pose applied last tick
    pivot: np.ndarray         # (3,) posture pivot, nominal body frame
    dt: float                 # s, the gait step's dt
    landing: np.ndarray       # (6, 3) where each swing ends (gait.touchdown_points)
    rotation: np.ndarray      # (3, 3) body -> world, the attitude estimate (eq. 10)


class FootholdObservation(NamedTuple):
    """What a foothold source is shown after touch-down (``observe``)."""
    t: float                  # s, controller time
    feet: np.ndarray          # (6, 3) the feet as commanded (all offsets), nominal body frame
    support: np.ndarray       # (6,) bool, feet on the ground (touchdown.support_mask)
    stance: np.ndarray        # (6,) bool, the gait's stance legs (a foot no longer moving)
    landed: np.ndarray        # (6,) bool, feet that found the ground since their lift-off
    pose: BodyPose            # the body pose applied last tick
    pivot: np.ndarray         # (3,) posture pivot
    rotation: np.ndarray      # (3, 3) body -> world


class FootholdSource:
    """Evidence of the ground under the feet. This base class is the plane gait.

    ``heights(query)`` returns (6,) height offsets, m, along the body z axis, to add
    to the gait's foot targets -- or ``None`` for none (the nominal plane).
    ``copy()`` returns an independent copy (``ControllerState.copy``); a stateless
    source returns itself.
    """

    name = "plane"
    #: False: ``heights`` are offsets added to the gait's feet (the oracle); True: they
    #: are where the ground is expected, and with touch-down on the swings fly there
    #: and the contacts confirm it (the ground model, ``touchdown.update(expect=...)``)
    expects = False

    def heights(self, query: FootholdQuery) -> Optional[np.ndarray]:
        return None

    def observe(self, observation: FootholdObservation) -> None:
        """The feet after touch-down (evidence for a source that learns); default none."""

    def crease(self) -> float:
        """rad, the sharpest change of surface direction the source knows of (0: none)."""
        return 0.0

    def copy(self) -> "FootholdSource":
        return self


PLANE = FootholdSource()


def gait_step(s: "ControllerState", vx: float, vy: float, wz: float,
              dt: float) -> Tuple[np.ndarray, np.ndarray]:
    """``gait.step`` with the foothold source's heights applied to its feet.

    Heights that are not a finite (6,) array are not used (the last good ones stay)
    and latch the fault ``footholds`` (HOLD): a broken source never reaches the IK.
    """
    feet, stance = gait.step(s.gp, s.gs, vx, vy, wz, dt, stop_in_place(s))
    src = s.footholds
    if src is PLANE or src.expects:     # (an expecting source needs touch-down: ``walk``)
        return feet, stance
    dz = src.heights(_query(s, feet, stance, dt))
    if dz is not None:
        dz = np.asarray(dz, float)
        if dz.shape != (6,) or not np.isfinite(dz).all():
            s.sup.latch("footholds", "foothold source %r gave heights %r (expected 6 finite "
                                     "values): not used" % (src.name, dz))
            dz = s.source_dz
        s.source_dz = dz
    if dz is None:
        return feet, stance
    out = np.array(feet, float)
    legs = s.gp.walking_legs                   # (a parked, failed foot hangs from the body)
    out[legs, 2] += dz[legs]
    return out, stance


def stop_in_place(s: "ControllerState") -> bool:
    """Stops set the feet down where they are (``gait.step(in_place=True)``): the support
    plane of this tick (``controller._support``) is steeper than
    ``gait.stop_in_place_pitch_deg``."""
    return s.support.pitch > s.params.cfg.gait.stop_in_place_pitch


def frozen(s: "ControllerState", feet: np.ndarray) -> np.ndarray:
    """The feet with every foothold offset as it stands, no new evidence taken (sitting
    down, the five-leg switch): the foothold source's last heights on the walking legs,
    then touch-down's offsets. Without them the feet would jump back to the plane."""
    dz = s.source_dz
    if dz is not None:
        feet = np.array(feet, float)
        legs = s.gp.walking_legs
        feet[legs, 2] += dz[legs]
    return touchdown_frozen(s, feet)


def touchdown_hold(s: "ControllerState", contacts: Optional[np.ndarray], dt: float) -> bool:
    """Pause the gait this tick: a foot is about to end its swing without ground."""
    tp = s.params.cfg.touchdown
    if not tp.enabled:
        return False
    du = dt / max(s.gp.t_swing, 1e-9)
    return touchdown.plan(tp, s.td, gait.swing_progress(s.gp, s.gs), du, s.gp.walking_legs,
                          contacts)


def _leg_reaches(s: "ControllerState", leg: int, foot: np.ndarray) -> bool:
    """Can ``leg`` put its foot at ``foot`` (nominal body frame) with the body pose of
    the last tick (posture tilt, shift, crouch)? For a probing foot only."""
    rx, ry = s.pose.rotation
    posed = kinematics.body_pose_feet(foot[None, :], s.pose.translation, rx=rx, ry=ry,
                                      pivot=s.pivot)[0]
    try:
        kinematics.leg_ik(s.params.cfg, leg, posed)
    except kinematics.IKError:
        return False
    return True


def _lean_ahead(s: "ControllerState") -> bool:
    """Level toward where the swinging feet will land (``ground_model.level_ahead``) only
    while the stability margin of the last tick has ``ahead_margin`` to spare: leaning
    to the ground ahead tips the CoG over a crest (a fall on ridge-30/-30 without it)."""
    gm = s.params.cfg.ground_model
    return gm.level_ahead and s.margin > gm.ahead_margin


def _swing_shape(s: "ControllerState") -> Tuple[float, float, float]:
    gm = s.params.cfg.ground_model
    return gm.rise_until, gm.drop_from, gm.swing_rate


def touchdown_frozen(s: "ControllerState", feet: np.ndarray) -> np.ndarray:
    """The feet with the current foothold offsets, nothing updated (sitting, five-leg)."""
    if not s.params.cfg.touchdown.enabled:
        return feet
    return touchdown.follow(s.td, feet, gait.swing_progress(s.gp, s.gs),
                            gait.touchdown_heights(s.gp), s.gp.walking_legs)


def touchdown_place(s: "ControllerState", feet: np.ndarray, stance: np.ndarray,
                    contacts: Optional[np.ndarray], dt: float,
                    expect: Optional[np.ndarray] = None) -> Tuple[np.ndarray, np.ndarray]:
    """The gait's feet with the foothold offsets and the feet really on the ground
    (``touchdown.py``); latches ``foothold`` (a foot found no ground) and ``contacts``
    (the sensor reads fail, or a switch never opens)."""
    tp = s.params.cfg.touchdown
    if not tp.enabled:
        return feet, stance
    td = s.td
    out, support = touchdown.update(tp, td, feet, gait.swing_progress(s.gp, s.gs),
                                    gait.touchdown_heights(s.gp), s.gp.neutral[:, :2],
                                    s.gp.walking_legs, contacts, dt,
                                    reach_ok=lambda i, f: _leg_reaches(s, i, f),
                                    expect=expect, swing_shape=_swing_shape(s),
                                    level_rate=None if expect is None
                                    else s.params.cfg.ground_model.level_rate,
                                    level_ahead=_lean_ahead(s))
    latched = s.sup.latched
    if tp.stop_on_missing and any_set(td.missing) and "foothold" not in latched:
        if any_set(td.lost):
            s.sup.latch("foothold", "foot %s lost its ground as it took the load (contact "
                        "open %.0f ms in its first %.0f ms of stance: a roof edge?)"
                        % (", ".join(str(i) for i in np.flatnonzero(td.lost)),
                           tp.hold_open * 1e3, tp.hold_check * 1e3))
        else:
            s.sup.latch("foothold", "no ground under foot %s within %.0f mm below the others"
                        % (", ".join(str(i) for i in np.flatnonzero(td.missing)),
                           tp.max_depth * 1e3))
    if "contacts" not in latched:
        if td.bad_reads >= tp.fault_ticks:
            s.sup.latch("contacts", "foot contact sensors: %d reads in a row failed"
                        % td.bad_reads)
        elif any_set(td.stuck):
            s.sup.latch("contacts", "the contact switch of foot %s never opened during a "
                        "swing (stuck closed?)" % ", ".join(str(i) for i in
                                                          np.flatnonzero(td.stuck)))
    return out, support


def _query(s: "ControllerState", feet: np.ndarray, stance: np.ndarray, dt: float,
           rotation: Optional[np.ndarray] = None) -> FootholdQuery:
    """The query of this tick; ``rotation``: the estimate stage's (computed anew if not
    given)."""
    gs = s.gs
    return FootholdQuery(feet, stance, s.gp, s.pose, s.pivot, dt,
                         gait.touchdown_points(s.gp, gs.vx, gs.vy, gs.wz),
                         attitude.rotation(s.att) if rotation is None else rotation)


def walk(s: "ControllerState", vx: float, vy: float, wz: float, contacts: Optional[np.ndarray],
         dt: float, rotation: Optional[np.ndarray] = None) -> Tuple[np.ndarray, np.ndarray]:
    """Walking / standing footholds: the gait (paused while a foot searches), the foothold
    source's heights, then touch-down. A source that ``expects`` (the ground model)
    with touch-down on: its heights are where each swing flies to, and the source is
    shown the feet after touch-down (odometry, evidence)."""
    if not s.params.cfg.touchdown.enabled:
        return gait_step(s, vx, vy, wz, dt)
    # a foot searching for the ground pauses the gait (touchdown.py)
    hold = touchdown_hold(s, contacts, dt)
    src = s.footholds
    if not src.expects:
        feet, stance = gait_step(s, vx, vy, wz, 0.0 if hold else dt)
        return touchdown_place(s, feet, stance, contacts, dt)
    k = _crease_speed(s, src)
    feet, stance = gait.step(s.gp, s.gs, k * vx, k * vy, k * wz, 0.0 if hold else dt,
                             stop_in_place(s))
    q = _query(s, feet, stance, dt, rotation)
    expect = src.heights(q)
    if expect is not None:
        expect = np.asarray(expect, float)
        if expect.shape != (6,) or not all_set(np.isfinite(expect)):
            s.sup.latch("footholds", "foothold source %r expected the ground at %r "
                                     "(expected 6 finite values): not used" % (src.name, expect))
            expect = None
    out, support = touchdown_place(s, feet, stance, contacts, dt, expect)
    src.observe(FootholdObservation(s.t, out, support, stance, s.td.landed.copy(), s.pose,
                                    s.pivot, q.rotation))
    _check_crease(s, src)
    return out, support


def _crease_speed(s: "ControllerState", src: FootholdSource) -> float:
    """Fraction of the commanded twist to walk: ``ground_model.crease_speed`` while the
    source knows a crease of ``crease_slow_deg`` or more (a shorter stride spans less
    height under the body: the legs' range is the limit at a crest), else 1."""
    gm = s.params.cfg.ground_model
    return gm.crease_speed if src.crease() >= gm.crease_slow else 1.0


def _check_crease(s: "ControllerState", src: FootholdSource) -> None:
    """A crease sharper than ``ground_model.max_crease_deg`` (the ridge of a 30 deg roof
    is a 60 deg change) is beyond what the gait can step over: the first feet that
    felt it stop the walk (fault ``crease``, HOLD) before the body follows them over it
    (it did: falls on ridge-30/-30 without this check, and 1 in 10 at a 50 deg limit)."""
    if "crease" in s.sup.latched:
        return
    a = src.crease()
    limit = s.params.cfg.ground_model.max_crease
    if a > limit:
        s.sup.latch("crease", "a crease of %.0f deg ahead (more than %.0f deg)"
                    % (math.degrees(a), math.degrees(limit)))
