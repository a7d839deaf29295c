"""Body pose: posture compensation (paper eq. 10-12 applied), its limits, and the IK.

The body's pose relative to the nominal stance is one value, ``BodyPose``, made
of named parts, the way Syropod's pose controller sums its named poses:

* ``tilt_rx``, ``tilt_ry`` -- the posture compensation of the fuzzy PD
  (``posture.py``), slew-limited and, while walking, kept inside the
  compensation box (``CompensationBoxes``);
* ``shift_x``, ``shift_y`` -- with ``loop.compensation_overflow: shift``, the
  body translation that moves the CoG as far as the tilt the box forbids
  would have (``equivalent_shift``);
* ``crouch`` -- the body lowered by a supervisor CROUCH (``loop.crouch_drop``).

``BodyPose.translation`` and ``BodyPose.rotation`` compose the parts; a new
contribution is a new field here, added in those two places and produced by
the stage that owns it. Leaning away from a probing foot (``touchdown.py``) is
*not* a body-pose part: it moves the feet on the ground, not the body, because
the probing foot itself must keep its x/y.

``pose_stage`` is the tick's body-pose stage: posture control on the feet the
footholds stage placed, the limits (box, slew, back-off at a joint limit), the
body-pose IK for the 18 joints and the stability margin of the result. It
stores the applied pose in ``state.pose`` and the posture state in
``state.post`` (in place) and returns a fresh ``Motion``.

Posture compensation and the joint limits: at the vendor standing pose the
femur has only ~15 deg (about 19 mm of foot lift) before its -45 deg limit, and
the swing height h and the compensation tilt compete for it. Standing still
the compensation is limited only by the supporting legs (bisection back-off
when a stance leg would leave its limits; about 5 deg on a 4/12 roof).
Walking, it is kept inside the compensation box -- the tilt at which every
working leg can still lift its foot h above its neutral foothold (+-0.6 deg
with h = 15 mm); the tilt slews into that box when walking starts. What the
box forbids is not lost with ``loop.compensation_overflow: shift`` (default):
the body is translated instead, by the amount that puts the CoG where the full
tilt about the ground pivot would have put it (up to ~19 mm for the 12 deg
limit), and the CoG error fed back to the posture controller includes that
shift. In the sim on 4/12 this halves the CoG offset while walking (-28 -> -13
mm) and raises the minimum true stability margin 61 -> 71 mm (6/12: 46 -> 58
mm). ``clip`` drops it (the paper-literal tilt-only compensation). A taller
stance (``gait.stance_height_mm``, e.g. 115 mm: +-4 deg) widens the box.
"""
from typing import TYPE_CHECKING, Dict, NamedTuple, Optional, Tuple

import numpy as np

from . import gait, kinematics, posture, stability
from .masks import all_set

if TYPE_CHECKING:     # annotations only: the controller imports this module
    from .controller import ControllerParams, ControllerState

BACKOFF_ITERATIONS = 5   # posture back-off bisection steps at a joint limit

Box = Tuple[float, float, float, float]


class BodyPose(NamedTuple):
    """The body pose applied, relative to the nominal stance (nominal body frame)."""
    tilt_rx: float = 0.0      # rad, posture compensation about x (pitch)
    tilt_ry: float = 0.0      # rad, posture compensation about y (roll)
    shift_x: float = 0.0      # m, overflow shift (the tilt the box forbids, as a translation)
    shift_y: float = 0.0
    crouch: float = 0.0       # m, body lowered (supervisor CROUCH)

    @property
    def translation(self) -> Tuple[float, float, float]:
        """Body displacement, m: the shift parts and the crouch."""
        return (self.shift_x, self.shift_y, -self.crouch)

    @property
    def rotation(self) -> Tuple[float, float]:
        """(rx, ry), rad: the tilt parts."""
        return (self.tilt_rx, self.tilt_ry)

    @property
    def moved(self) -> bool:
        """Any part away from the nominal stance."""
        return self != NEUTRAL

    @property
    def compensating(self) -> bool:
        """The posture parts (tilt or overflow shift) are non-zero."""
        return self[:4] != _NO_POSTURE

    def with_posture(self, rx: float, ry: float, sx: float, sy: float) -> "BodyPose":
        """This pose with the posture parts (tilt, overflow shift) replaced, every other
        part kept (faster than ``_replace``: it runs every tick)."""
        return BodyPose._make((rx, ry, sx, sy) + self[4:])


NEUTRAL = BodyPose()
_NO_POSTURE = (0.0, 0.0, 0.0, 0.0)


class Motion(NamedTuple):
    """What a tick commands (the body-pose stage's result, or a mode's joint ramp)."""
    targets: Optional[np.ndarray]   # (6, 3) joint angles, rad; None: hold the last ones
    torque: bool = True
    margin: float = float("inf")    # m, stability margin of the commanded stance (estimate)
    ik_ok: bool = True              # every supporting leg holds its foothold in its limits


def posed_feet(feet: np.ndarray, pose: BodyPose, pivot: np.ndarray, gp: gait.GaitParams,
               park_blend: float) -> np.ndarray:
    """The feet in the body frame after the body pose (``kinematics.body_pose_feet``).

    A parked (failed) foot hangs from the body, not from the ground: the body pose
    must not move it (it would be driven into its joint limits). During the
    five-leg transition's lift it blends from ground-fixed to body-fixed
    (``park_blend`` 0 -> 1; 1 once parked).
    """
    # pose.translation / pose.rotation, unpacked here: this runs for every tick
    out = kinematics.body_pose_feet(feet, (pose.shift_x, pose.shift_y, -pose.crouch),
                                    rx=pose.tilt_rx, ry=pose.tilt_ry, pivot=pivot)
    if gp.kind == "five_leg":
        leg = gp.failed_leg
        w = park_blend
        if w > 0.0:
            out[leg] = (1.0 - w) * out[leg] + w * feet[leg]
    return out


def equivalent_shift(cog: Tuple[float, float, float], pivot: np.ndarray, drx: float,
                     dry: float, rx: float, ry: float) -> Tuple[float, float]:
    """Body translation (x, y), m, nominal frame, that moves the CoG as far as
    tilting by (drx, dry) instead of (rx, ry) about ``pivot`` would:
    [R(d) (c - p) - R(applied) (c - p)]_xy."""
    if drx == rx and dry == ry:
        return 0.0, 0.0
    cx = cog[0] - float(pivot[0])
    cy = cog[1] - float(pivot[1])
    cz = cog[2] - float(pivot[2])
    out = [0.0, 0.0]
    for sign, ax, ay in ((1.0, drx, dry), (-1.0, rx, ry)):
        (r00, r01, r02), (r10, r11, r12) = kinematics.rotation_rows_xy(ax, ay)
        out[0] += sign * (r00 * cx + r01 * cy + r02 * cz)
        out[1] += sign * (r10 * cx + r11 * cy + r12 * cz)
    return out[0], out[1]


class CompensationBoxes:
    """(rx_lo, rx_hi, ry_lo, ry_hi), rad: compensation angles the legs can follow, per gait.

    The posture compensation must leave every working leg room to lift its
    foot ``h`` above its neutral foothold (the femur limit is close at the
    standing pose; without this the swing feet drag on a slope). Found once
    per gait by bisection along each axis, then shrunk until the four corners
    are feasible too; cached (derived from the config, read-only afterwards).
    """

    def __init__(self, cfg) -> None:
        self.cfg = cfg
        self._boxes: Dict[Tuple[int, float], Box] = {}

    def __call__(self, gp: gait.GaitParams) -> Box:
        box = gp.__dict__.get("_comp_box")      # per gait object: asked every walking tick
        if box is None:
            key = (gp.failed_leg, gp.height)
            box = self._boxes.get(key)
            if box is None:
                box = self._boxes[key] = self._find(gp)
            object.__setattr__(gp, "_comp_box", box)   # (a cache, as gp.neutral_list)
        return box

    def _find(self, gp: gait.GaitParams) -> Box:
        cfg = self.cfg
        lifted = gp.neutral.copy()
        lifted[:, 2] += gp.height
        work = np.ones(6, bool)
        if gp.failed_leg >= 0:
            work[gp.failed_leg] = False
        pivot = posture.posture_pivot(cfg.posture, gp.neutral)
        lim = cfg.posture.max_compensation

        def ok(rx: float, ry: float) -> bool:
            r = kinematics.legs_ik(cfg, kinematics.body_pose_feet(lifted, rx=rx, ry=ry,
                                                                  pivot=pivot))
            return bool((r.reachable & r.in_limits)[work].all())

        if not ok(0.0, 0.0):
            return (0.0, 0.0, 0.0, 0.0)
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
        return (rx_lo, rx_hi, ry_lo, ry_hi)


def in_box(box: Box, pose: BodyPose) -> bool:
    rx_lo, rx_hi, ry_lo, ry_hi = box
    return rx_lo <= pose.tilt_rx <= rx_hi and ry_lo <= pose.tilt_ry <= ry_hi


def _posture_target(p: "ControllerParams", s: "ControllerState", feet: np.ndarray,
                    stance: np.ndarray, R: np.ndarray, dt: float,
                    posture_on: bool) -> Tuple[float, float]:
    """The compensation the posture controller asks for (eq. 11-12), before the limits."""
    if not posture_on:
        return s.post.comp_rx, s.post.comp_ry
    pose = s.pose
    # the footprint of the legs that can support (a parked, failed foot is no
    # support: counting it would pull the CoG back toward the failed corner)
    nominal = s.gp.support_neutral
    if pose.shift_x != 0.0 or pose.shift_y != 0.0:
        nominal = nominal.copy()
        nominal[:, 0] -= pose.shift_x
        nominal[:, 1] -= pose.shift_y
    e_x, e_y = posture.cog_error(p.cfg.posture, p.cog, feet, stance, R, nominal, pose.tilt_rx,
                                 pose.tilt_ry, s.pivot)
    drx, dry, _ = posture.posture_update(p.cfg.posture, p.scheduler, s.post, e_x, e_y, dt)
    return drx, dry


def _limited_pose(p: "ControllerParams", s: "ControllerState", drx: float, dry: float,
                  dt: float, box: bool, quiet: bool) -> BodyPose:
    """The posture target inside the walking box, slewed from last tick's tilt; with
    ``shift`` overflow the rest as a body translation. ``quiet`` (standing still,
    posture control on): the pose changes only once the target is more than
    ``posture.hold_deadband_deg`` from it -- IMU noise through the posture loop
    would otherwise dither the joints by a servo step, and on a steep roof every
    joint motion lets the feet slip downhill."""
    pose = s.pose
    rx0, ry0 = pose.tilt_rx, pose.tilt_ry
    trx, try_ = drx, dry
    db = p.cfg.posture.hold_deadband
    if quiet and abs(trx - rx0) <= db and abs(try_ - ry0) <= db:
        return pose
    if box:
        rx_lo, rx_hi, ry_lo, ry_hi = p.comp_box(s.gp)
        trx = min(rx_hi, max(rx_lo, trx))
        try_ = min(ry_hi, max(ry_lo, try_))
    step = p.cfg.posture.max_rate * dt
    crx = rx0 + max(-step, min(step, trx - rx0))
    cry = ry0 + max(-step, min(step, try_ - ry0))
    sx, sy = pose.shift_x, pose.shift_y
    if p.cfg.loop.compensation_overflow == "shift":
        # what the tilt cannot do, a body shift does: the translation that puts
        # the CoG where the full tilt about the pivot would have put it
        sx, sy = equivalent_shift(p.cog, s.pivot, drx, dry, crx, cry)
    elif crx != drx or cry != dry:
        s.post.comp_rx, s.post.comp_ry = crx, cry         # no wind-up
    return BodyPose._make((crx, cry, sx, sy) + pose[4:])      # = pose.with_posture(...)


def _back_off(p: "ControllerParams", s: "ControllerState", feet: np.ndarray, stance: np.ndarray,
              pose: BodyPose, park: float):
    """A supporting leg cannot follow the compensation (rare inside the box): back the
    tilt and shift off by bisection on a common scale, written into the posture state.
    Returns (pose, feet_cmd, ik, ok)."""
    lo, hi = 0.0, 1.0
    best = None
    for _ in range(BACKOFF_ITERATIONS):
        k = 0.5 * (lo + hi)
        trial = pose.with_posture(k * pose.tilt_rx, k * pose.tilt_ry, k * pose.shift_x,
                                  k * pose.shift_y)
        fk = posed_feet(feet, trial, s.pivot, s.gp, park)
        ik_k = kinematics.legs_ik(p.cfg, fk)
        ok_k = ik_k.reachable & ik_k.in_limits
        if ok_k[stance].all():
            lo, best = k, (fk, ik_k, ok_k)
        else:
            hi = k
    if best is None:
        fk = posed_feet(feet, pose.with_posture(0.0, 0.0, 0.0, 0.0), s.pivot, s.gp, park)
        ik_k = kinematics.legs_ik(p.cfg, fk)
        best = (fk, ik_k, ik_k.reachable & ik_k.in_limits)
    s.post.comp_rx, s.post.comp_ry = lo * s.post.comp_rx, lo * s.post.comp_ry
    backed = pose.with_posture(lo * pose.tilt_rx, lo * pose.tilt_ry, lo * pose.shift_x,
                               lo * pose.shift_y)
    return (backed,) + best


def holds(p: "ControllerParams", s: "ControllerState", feet: np.ndarray, stance: np.ndarray,
          pose: BodyPose, park: float = 1.0) -> bool:
    """Every supporting leg can hold its foothold (``feet``, nominal frame) at ``pose``."""
    ik = kinematics.legs_ik(p.cfg, posed_feet(feet, pose, s.pivot, s.gp, park))
    return bool((ik.reachable & ik.in_limits)[stance].all())


def pose_stage(p: "ControllerParams", s: "ControllerState", feet: np.ndarray, stance: np.ndarray,
               R: np.ndarray, dt: float,
               posture_on: bool, box: bool = False, park: float = 1.0,
               hold: bool = False) -> Motion:
    """Posture compensation + limits + body-pose IK + stability margin (see module doc).

    feet, stance -- the footholds stage's output (nominal body frame)
    R            -- estimated body -> world rotation (eq. 10)
    posture_on   -- run the posture controller (False: hold / relax its output)
    box          -- walking: keep the tilt inside the compensation box (entered at
                    the posture slew rate), so the swing legs keep their lift headroom;
                    standing still only the supporting legs limit it (back-off)
    park         -- five-leg parked-foot blend (``posed_feet``)
    hold         -- keep last tick's pose as it is, no posture update (a supervisor
                    HOLD or SIT: on a steep roof every joint motion lets the feet slip)
    ``s.pose`` is the pose applied last tick on entry and this tick's on return.
    """
    s.stance = stance
    prev = s.pose
    if hold:
        pose = prev
    else:
        drx, dry = _posture_target(p, s, feet, stance, R, dt, posture_on)
        pose = _limited_pose(p, s, drx, dry, dt, box, posture_on and not box)
    feet_cmd = posed_feet(feet, pose, s.pivot, s.gp, park) if pose != NEUTRAL else feet
    ik = kinematics.legs_ik(p.cfg, feet_cmd)
    ok = ik.reachable & ik.in_limits
    # A swing foot clamped at a joint limit only rises less; the fault that
    # matters is a supporting leg that cannot hold its foothold.
    ik_ok = all_set(ok[stance])
    if not ik_ok and not box and pose != prev:
        # standing still: keep last tick's pose if the legs still hold it (a back-off
        # bisected anew every tick dithers the joints, and the feet creep downhill)
        fk = posed_feet(feet, prev, s.pivot, s.gp, park)
        ik_p = kinematics.legs_ik(p.cfg, fk)
        ok_p = ik_p.reachable & ik_p.in_limits
        if ok_p[stance].all():
            pose, feet_cmd, ik, ok, ik_ok = prev, fk, ik_p, ok_p, True
    if not ik_ok and pose.compensating:
        pose, feet_cmd, ik, ok = _back_off(p, s, feet, stance, pose, park)
        ik_ok = bool(ok[stance].all())
    s.pose = pose
    margin = stability.stability_margin(feet_cmd, stance, R, p.cog)
    return Motion(ik.angles, True, margin, ik_ok)
