"""Periodic gaits driven by a commanded body twist (paper section 2.2.2, generalised).

Frames and units: feet are in the *nominal* body frame {c} (+x right, +y
forward, +z up), metres; the posture controller tilts the body afterwards
(``kinematics.body_pose_feet``). Time in seconds.

Phase
    One cycle of ``period`` seconds; the cycle phase ``phase`` runs 0 -> 1. Leg
    ``i`` has a swing-start offset ``offsets[i]``; its local phase
    ``lam = (phase - offsets[i]) mod 1`` is in the *swing window* for
    ``lam < 1 - duty`` and in the *stance window* otherwise. Each foot is either
    in stance (on the ground) or in swing; ``stance_mask`` is exposed every tick
    (the stability margin and the posture controller use it).

Gaits (``kind``)
    * ``tripod`` -- set A = (R1, L2, R3) = legs RF, LM, RR = (0, 4, 2) swings
      at phase 0, set B = (LF, RM, LR) = (5, 1, 3) at phase 1/2. Starting from
      six feet down this is the four-step sequence of Fig. 4: (a) all six
      down, (b) set A swings forward, (c) set B swings while set A thrusts, (d)
      set A swings again. At least three feet are down at every instant.
    * ``wave`` -- one leg at a time, back to front on the right then the left
      (RR, RM, RF, LR, LM, LF), duty >= 5/6: five feet down.
    * ``ripple`` -- two legs at a time, never neighbours, contralateral legs
      half a cycle apart, duty >= 2/3: four feet down.
    * ``five_leg`` -- one leg is marked failed: it is raised and parked clear
      of the ground (``park`` position, never lifted/lowered again), the other
      five swing one at a time in wave order (duty >= 4/5: four feet down). The
      body is shifted away from the failed leg (``five_leg_shift``: the
      neutral footholds of the working legs move toward the failed corner in
      the body frame) so that the CoG stays inside every 4-foot support polygon.
    ``cfg.gait.duty_factor`` is a lower bound: each kind raises it to its
    minimum above so swings never overlap in a way that breaks the kind's
    feet-down guarantee.

Stride from the body twist (eq. 16-19 generalised)
    The command is a body twist (vx, vy, yaw_rate). A stance foot moves in the
    body frame with ``v_foot(p) = -(v + w x p)`` (rigid ground); over the
    stance duration ``T_st = duty * period`` the foot at neutral position ``n``
    covers the stride vector ``s = (v + w x n) T_st``. Swing goes from wherever
    the foot lifted (the end of its stance) to the touch-down point
    ``n + s/2``, so a steady gait's stance runs from ``n + s/2`` to ``n - s/2``
    (eq. 19: linear at body speed when yaw_rate = 0). The twist is limited so
    that no foot's |s| exceeds ``max_stride`` (the whole twist is scaled, the
    feet stay consistent), |v| <= max_speed, |w| <= max_yaw_rate, and it ramps
    toward the command at ``accel`` (m/s^2) / ``yaw_accel`` (rad/s^2): smooth
    start and stop.

    Stance feet are integrated every tick as one rigid motion (all stance feet
    move together, so nothing slips), with exact sub-tick timing of lift-off
    and touch-down: a foot lifts off exactly where its stance ended and lands
    exactly on the swing's end point.

Start and stop
    Walking starts with phase 0 (set A lifts first). A leg whose swing window
    is already half-way through at start stays down for that window ("skip").
    To stop, the command goes to zero; the twist ramps down, every foot that is
    not at its neutral foothold swings there (touch-down at ``n``), feet that
    already are stay down, and only when all feet are down within
    ``stop_tolerance`` of their neutral footholds does the gait report
    ``active = False`` (standing).
"""
import math
import struct
from dataclasses import dataclass
from typing import Optional, Sequence, Tuple

import numpy as np

from . import bezier
from .config import GaitConfig

KINDS = ("tripod", "wave", "ripple", "five_leg")
SET_A = (0, 4, 2)   # R1, L2, R3 = RF, LM, RR
SET_B = (5, 1, 3)   # L1, R2, L3 = LF, RM, LR
WAVE_ORDER = (2, 1, 0, 3, 4, 5)   # RR, RM, RF, LR, LM, LF
MIN_DUTY = {"tripod": 0.5, "wave": 5.0 / 6.0, "ripple": 2.0 / 3.0, "five_leg": 0.8}
_EPS = 1e-9


def gait_offsets(kind: str, failed_leg: int = -1) -> Tuple[float, ...]:
    """Swing-start phase of each leg (6,) for a gait kind."""
    if kind == "tripod":
        off = [0.0] * 6
        for i in SET_B:
            off[i] = 0.5
        return tuple(off)
    if kind == "wave":
        off = [0.0] * 6
        for k, i in enumerate(WAVE_ORDER):
            off[i] = k / 6.0
        return tuple(off)
    if kind == "ripple":
        # RR 0, RM 1/3, RF 2/3 on the right; the left side half a cycle later.
        return (2.0 / 3.0, 1.0 / 3.0, 0.0, 0.5, 5.0 / 6.0, 1.0 / 6.0)
    if kind == "five_leg":
        if not 0 <= failed_leg < 6:
            raise ValueError("five_leg gait needs a failed leg index 0..5, got %r" % (failed_leg,))
        off = [0.0] * 6
        order = [i for i in WAVE_ORDER if i != failed_leg]
        for k, i in enumerate(order):
            off[i] = k / 5.0
        return tuple(off)
    raise ValueError("unknown gait kind %r (expected one of %s)" % (kind, ", ".join(KINDS)))


@dataclass(frozen=True)
class GaitParams:
    """The gait that runs: its config section plus what is derived from it.

    Settings are read from ``config`` (the ``gait:`` section, with the CLI's swing
    override applied to it); the fields here are only what the config does not say
    directly: the gait kind (``five_leg`` when a leg is failed), the duty factor
    and period after the kind's minimum and ``min_swing_time``, the phase offsets
    and the neutral footholds.
    """
    config: GaitConfig
    kind: str
    period: float             # s, cfg period stretched so no swing is shorter than min_swing_time
    duty: float               # cfg duty factor, at least the kind's minimum
    offsets: Tuple[float, ...]
    neutral: np.ndarray       # (6, 3) neutral footholds (nominal body frame)
    failed_leg: int = -1      # -1: none
    park: Optional[np.ndarray] = None   # (3,) parked foot of the failed leg
    stop_tolerance: float = 0.002       # m
    max_dt: float = 0.05      # s, a longer gap (overrun) is clamped

    @property
    def swing(self) -> str:
        """bezier | semicircle"""
        return self.config.swing

    @property
    def control(self) -> str:
        """Bezier horizontal control points: matched | paper"""
        return self.config.bezier_control

    @property
    def height(self) -> float:
        """m, true maximum swing clearance"""
        return self.config.swing_height

    @property
    def max_stride(self) -> float:
        return self.config.max_stride

    @property
    def max_speed(self) -> float:
        return self.config.max_speed

    @property
    def max_yaw_rate(self) -> float:
        return self.config.max_yaw_rate

    @property
    def accel(self) -> float:
        return self.config.accel

    @property
    def yaw_accel(self) -> float:
        return self.config.yaw_accel

    @property
    def neutral_list(self):
        """The neutral footholds as nested Python lists (cached; for the per-leg loop)."""
        cached = self.__dict__.get("_neutral_list")
        if cached is None:
            cached = self.neutral.tolist()
            object.__setattr__(self, "_neutral_list", cached)
        return cached

    @property
    def support_neutral(self) -> np.ndarray:
        """(N, 3) neutral footholds of the legs that can carry the body: all six, or
        the five working ones when a leg is failed (its parked foot is no support)."""
        cached = self.__dict__.get("_support_neutral")
        if cached is None:
            cached = self.neutral if self.failed_leg < 0 else np.delete(
                self.neutral, self.failed_leg, axis=0)
            object.__setattr__(self, "_support_neutral", cached)
        return cached

    @property
    def walking_legs(self) -> np.ndarray:
        """(6,) bool, the legs that walk: all six, or all but the failed (parked) one."""
        cached = self.__dict__.get("_walking_legs")
        if cached is None:
            cached = np.ones(6, bool)
            if self.failed_leg >= 0:
                cached[self.failed_leg] = False
            cached.flags.writeable = False
            object.__setattr__(self, "_walking_legs", cached)
        return cached

    @property
    def swing_fraction(self) -> float:
        return 1.0 - self.duty

    @property
    def t_stance(self) -> float:
        return self.duty * self.period

    @property
    def t_swing(self) -> float:
        return (1.0 - self.duty) * self.period

    @classmethod
    def from_config(cls, cfg, kind: Optional[str] = None, failed_leg: Optional[int] = None,
                    neutral: Optional[np.ndarray] = None) -> "GaitParams":
        """The gait of ``cfg.gait`` (another swing: ``cfg.with_arm(swing=...)``); ``kind`` /
        ``failed_leg`` override it."""
        from . import kinematics
        g = cfg.gait
        if failed_leg is None:
            failed_leg = g.failed_leg
        if kind is None:
            kind = "five_leg" if failed_leg >= 0 else g.type
        if kind not in KINDS:
            raise ValueError("unknown gait kind %r (expected one of %s)" % (kind, ", ".join(KINDS)))
        if kind != "five_leg":
            failed_leg = -1
        duty = max(float(g.duty_factor), MIN_DUTY[kind])
        # Gaits with more feet down swing each leg in a shorter part of the cycle;
        # stretch the cycle so no swing is quicker than min_swing_time (the servos
        # top out near 400 deg/s: a 0.16 s five-leg swing at the tripod period
        # asked for ~600 deg/s). Slower gaits are slower, as they should be.
        period = max(float(g.period), float(g.min_swing_time) / (1.0 - duty))
        nominal = kinematics.standing_feet(cfg) if neutral is None else np.array(neutral, float)
        nominal = np.array(nominal, float)
        park = None
        if kind == "five_leg":
            nominal, park = five_leg_footholds(cfg, nominal, failed_leg)
        return cls(config=g, kind=kind, period=period, duty=duty,
                   offsets=gait_offsets(kind, failed_leg), neutral=nominal,
                   failed_leg=failed_leg, park=park)


def five_leg_footholds(cfg, neutral: np.ndarray, failed_leg: int,
                       shift: Optional[float] = None) -> Tuple[np.ndarray, np.ndarray]:
    """Neutral footholds for the five working legs and the parked foot of the failed one.

    The working feet move ``shift`` metres toward the failed leg's hip in the
    body frame (= the body and its CoG move away from the failed corner). The
    failed foot is parked ``park_lift`` above its neutral foothold with the
    femur raised to 2 deg short of its limit (the only way to get real
    clearance: at the standing radius the femur limit allows ~19 mm), which
    puts it further out from the hip (``cfg.gait.five_leg_shift`` /
    ``five_leg_park_lift``).
    """
    from . import kinematics
    g = cfg.gait
    if shift is None:
        shift = g.five_leg_shift
    lift = g.five_leg_park_lift
    geo = cfg.geometry
    hip = np.array(geo.legs[failed_leg].hip, float)
    d = hip[:2] / max(float(np.hypot(hip[0], hip[1])), 1e-9)
    out = np.array(neutral, float)
    out[:, 0] += shift * d[0]
    out[:, 1] += shift * d[1]
    lim = cfg.joint_limits
    qf = float(lim[1, 0]) + math.radians(2.0)            # femur raised (negative = up)
    z_target = float(neutral[failed_leg][2]) + lift - float(hip[2])
    sin_t = (z_target - geo.femur * math.sin(-qf)) / geo.tibia
    phi_t = math.asin(max(-1.0, min(1.0, sin_t)))
    qt = min(float(lim[2, 1]), max(float(lim[2, 0]), phi_t + qf + 0.5 * math.pi))
    q = np.zeros((6, 3))
    q[failed_leg] = (0.0, qf, qt)
    park = kinematics.legs_fk(cfg, q)[failed_leg]
    out[failed_leg] = park
    return out, park


class GaitState:
    """Mutable gait state (one per controller; updated in place every tick)."""

    __slots__ = ("phase", "active", "feet", "swing", "skip", "p0", "vx", "vy", "wz")

    def __init__(self, feet: np.ndarray):
        self.phase = 0.0
        self.active = False
        self.feet = np.array(feet, float)        # (6, 3) current foot positions
        self.swing = np.zeros(6, bool)           # foot in the air
        self.skip = np.zeros(6, bool)            # in the swing window but staying down
        self.p0 = self.feet.copy()               # lift-off points
        self.vx = self.vy = self.wz = 0.0        # current (ramped) twist

    def copy(self) -> "GaitState":
        c = GaitState(self.feet)
        c.phase, c.active = self.phase, self.active
        c.swing, c.skip, c.p0 = self.swing.copy(), self.skip.copy(), self.p0.copy()
        c.vx, c.vy, c.wz = self.vx, self.vy, self.wz
        return c


def init_gait(gp: GaitParams, feet: Optional[np.ndarray] = None) -> GaitState:
    gs = GaitState(gp.neutral if feet is None else feet)
    if gp.failed_leg >= 0:
        gs.feet[gp.failed_leg] = gp.park
    return gs


def stance_mask(gp: GaitParams, gs: GaitState) -> np.ndarray:
    m = ~gs.swing
    if gp.failed_leg >= 0:
        m[gp.failed_leg] = False
    return m


def limit_twist(gp: GaitParams, vx: float, vy: float, wz: float) -> Tuple[float, float, float]:
    """Clamp a commanded twist to the speed, yaw-rate and stride limits.

    Asked every tick with the same command most of the time: the last answer is kept
    on ``gp`` (as ``neutral_list``), keyed by the command's exact bits (so 0.0 and -0.0
    are two commands, as they give two answers)."""
    if not (math.isfinite(vx) and math.isfinite(vy) and math.isfinite(wz)):
        raise ValueError("commanded twist must be finite, got (%r, %r, %r)" % (vx, vy, wz))
    key = struct.pack("3d", vx, vy, wz)
    last = gp.__dict__.get("_limited")
    if last is not None and last[0] == key:
        return last[1]
    out = _limit_twist(gp, vx, vy, wz)
    object.__setattr__(gp, "_limited", (key, out))     # (a cache, as gp.neutral_list)
    return out


def _limit_twist(gp: GaitParams, vx: float, vy: float, wz: float) -> Tuple[float, float, float]:
    g = gp.config
    sp = math.hypot(vx, vy)
    if sp > g.max_speed:
        k = g.max_speed / sp
        vx, vy = vx * k, vy * k
    wz = max(-g.max_yaw_rate, min(g.max_yaw_rate, wz))
    n = gp.neutral_list
    t = gp.t_stance
    worst = 0.0
    for i in range(6):
        if i == gp.failed_leg:
            continue
        sx = (vx - wz * n[i][1]) * t
        sy = (vy + wz * n[i][0]) * t
        worst = max(worst, math.hypot(sx, sy))
    if worst > g.max_stride:
        k = g.max_stride / worst
        vx, vy, wz = vx * k, vy * k, wz * k
    return vx, vy, wz


def _ramp(cur: float, target: float, step: float) -> float:
    d = target - cur
    if d > step:
        return cur + step
    if d < -step:
        return cur - step
    return target


def step(gp: GaitParams, gs: GaitState, vx_cmd: float, vy_cmd: float, wz_cmd: float,
         dt: float, in_place: bool = False) -> Tuple[np.ndarray, np.ndarray]:
    """Advance the gait by ``dt``; returns (feet (6, 3) nominal body frame, stance mask (6,)).

    Stopping (a zero command), the feet normally go home: the twist ramps down and every
    leg steps once more onto its neutral foothold. ``in_place`` (a steep roof:
    ``gait.stop_in_place_pitch_deg``, ``footholds.stop_in_place``): no leg lifts again
    once the command is zero; the feet that swing land, and the tick after which no foot
    is in the air the body stops where it stands (the twist is set to zero: six feet
    down, the targets simply stop changing). Every extra step on a steep roof lets the
    stance tripod slip (15 mm down a 7/12 roof for a stop from 0.05 m/s up it); the
    feet stay off their neutral footholds by up to half a stride.

    ``gs`` is updated in place; the returned arrays are fresh (the caller may keep
    them). Plain-float arithmetic per leg (a few numpy calls per tick in total); a
    swinging foot is ``bezier.swing_point`` (eq. 13-18) or ``bezier.semicircle_point``
    (baseline) from its lift-off point to ``touchdown_point``.
    """
    dt = min(max(float(dt), 0.0), gp.max_dt)
    target_zero = _ramp_twist(gp, gs, vx_cmd, vy_cmd, wz_cmd, dt)
    vx, vy, wz = gs.vx, gs.vy, gs.wz
    moving = abs(vx) > _EPS or abs(vy) > _EPS or abs(wz) > _EPS
    sw = gp.swing_fraction
    off = gp.offsets
    failed = gp.failed_leg

    if not gs.active:
        if not moving:
            return gs.feet.copy(), stance_mask(gp, gs)
        _start(gp, gs)

    feet = gs.feet.tolist()
    swing = gs.swing.tolist()
    skip = gs.skip.tolist()
    p0 = gs.p0.tolist()
    n = gp.neutral_list
    dlam = dt / gp.period
    t_st = gp.t_stance
    t_sw = gp.t_swing
    g = gp.config
    h = g.swing_height
    control = g.bezier_control
    semicircle = g.swing == "semicircle"
    tol = gp.stop_tolerance
    phase = gs.phase
    new_phase = (phase + dlam) % 1.0
    new_phase = 0.0 if new_phase > 1.0 - _EPS else new_phase
    for i in range(6):
        if i == failed:
            continue
        f = feet[i]
        lam = (phase - off[i]) % 1.0
        lam = 0.0 if lam > 1.0 - _EPS else lam
        tau = 0.0
        lift = False
        if lam < sw:                                   # swing window
            tau = _swing_window(i, f, swing, skip, lam, dlam, sw, dt, n[i], vx, vy, wz, t_st)
        elif lam + dlam >= 1.0 - _EPS:                 # stance window ends this tick
            if target_zero and (in_place or (not moving and _near(f, n[i], tol))):
                skip[i] = True                         # stopping: home (or in place): stay down
                tau = dt
            else:
                tau = ((1.0 - lam) / dlam if dlam > 0 else 1.0) * dt
                lift = True
        else:                                          # stance
            tau = dt
        if tau > 0.0 and moving:
            # rigid stance motion (body frame): p' = Rz(-w tau) (p - v tau)
            x = f[0] - vx * tau
            y = f[1] - vy * tau
            if wz != 0.0:
                c = math.cos(wz * tau)
                s = math.sin(wz * tau)
                f[0] = c * x + s * y
                f[1] = c * y - s * x
            else:
                f[0] = x
                f[1] = y
        if lift:
            swing[i] = True
            p0[i] = [f[0], f[1], f[2]]
        if swing[i]:
            lam1 = (new_phase - off[i]) % 1.0
            u = 0.0 if lam1 > 1.0 - _EPS else lam1 / sw
            u = 1.0 if u > 1.0 else u
            p3 = touchdown_point(n[i], vx, vy, wz, t_st)
            if semicircle:
                bezier.semicircle_point(f, p0[i], p3, u, h)
            else:
                bezier.swing_point(f, p0[i], p3, u, h, t_sw, control, vx, vy, wz)
    gs.phase = new_phase
    gs.feet[:] = feet
    gs.swing[:] = swing
    gs.skip[:] = skip
    gs.p0[:] = p0

    if in_place and target_zero and not any(swing):
        gs.vx = gs.vy = gs.wz = 0.0                    # six feet down: stop here
        moving = False
    if target_zero and not moving and not any(swing) and (in_place or _home(gp, feet)):
        gs.active = False
        gs.skip[:] = False
    return gs.feet.copy(), stance_mask(gp, gs)


def _ramp_twist(gp: GaitParams, gs: GaitState, vx_cmd: float, vy_cmd: float, wz_cmd: float,
                dt: float) -> bool:
    """Ramp the gait's twist toward the (limited) command, in ``gs``; True if the command
    is zero. Smooth start/stop: the linear velocity ramps along the error vector."""
    tvx, tvy, twz = limit_twist(gp, vx_cmd, vy_cmd, wz_cmd)
    ex, ey = tvx - gs.vx, tvy - gs.vy
    e = math.hypot(ex, ey)
    g = gp.config
    a = g.accel * dt
    if e > a:
        gs.vx += ex * a / e
        gs.vy += ey * a / e
    else:
        gs.vx, gs.vy = tvx, tvy
    gs.wz = _ramp(gs.wz, twz, g.yaw_accel * dt)
    return tvx == 0.0 and tvy == 0.0 and twz == 0.0


def _start(gp: GaitParams, gs: GaitState) -> None:
    """Start walking at phase 0: the legs whose swing starts now lift, those already
    inside their swing window skip it (they stay down until their next one)."""
    gs.active = True
    gs.phase = 0.0
    sw = gp.swing_fraction
    off = gp.offsets
    for i in range(6):
        if i == gp.failed_leg:
            continue
        lam = (-off[i]) % 1.0
        if lam < _EPS or lam > 1.0 - _EPS:
            gs.swing[i] = True
            gs.p0[i] = gs.feet[i]
        elif lam < sw:
            gs.skip[i] = True


def _swing_window(i: int, f, swing, skip, lam: float, dlam: float, sw: float, dt: float, ni,
                  vx: float, vy: float, wz: float, t_st: float) -> float:
    """A leg inside its swing window: the time it moves with the ground this tick.

    A swinging foot ends its swing exactly on P3 when the window ends this tick
    (then rides with the ground for the rest of the tick); a leg that skipped this
    swing (stopping, or inside the window when the gait started) rides with the
    ground all along and takes part again from the window's end.
    """
    if lam + dlam >= sw - _EPS:                        # window ends this tick
        fr = (sw - lam) / dlam if dlam > 0 else 1.0
        if swing[i]:                                   # touch-down exactly on P3
            f[0], f[1], f[2] = touchdown_point(ni, vx, vy, wz, t_st)
            swing[i] = False
            return (1.0 - fr) * dt
        skip[i] = False
        return dt
    return 0.0 if swing[i] else dt


def _near(f, ni, tol: float) -> bool:
    """The foot within ``tol`` of its neutral foothold (x, y)."""
    return abs(f[0] - ni[0]) < tol and abs(f[1] - ni[1]) < tol


def _home(gp: GaitParams, feet) -> bool:
    """Every walking foot within ``stop_tolerance`` of its neutral foothold (x, y)."""
    n = gp.neutral_list
    tol = gp.stop_tolerance
    for i in range(6):
        if i != gp.failed_leg and (abs(feet[i][0] - n[i][0]) >= tol
                                   or abs(feet[i][1] - n[i][1]) >= tol):
            return False
    return True


def touchdown_point(ni, vx: float, vy: float, wz: float, t_stance: float
                    ) -> Tuple[float, float, float]:
    """Touch-down point P3 = n + s/2 of the foot with neutral foothold ``ni`` (x, y, z).

    Eq. 18 (P3 = P0 + s) generalised to a body twist: the stride is
    ``s = (v + w x n) t_stance`` and a steady stance runs from n + s/2 to n - s/2.
    The one formula for where a swing ends: the swing curves' P3 and the
    touch-down in ``step``; its height is always ``ni[2]`` (``touchdown_heights``).
    """
    return (ni[0] + 0.5 * (vx - wz * ni[1]) * t_stance,
            ni[1] + 0.5 * (vy + wz * ni[0]) * t_stance,
            ni[2])


def swing_progress(gp: GaitParams, gs: GaitState) -> np.ndarray:
    """(6,) normalised swing time u in [0, 1] of each swinging foot, -1 for the others
    (feet in stance, skipping a swing, or parked)."""
    u = [-1.0] * 6
    sw = gp.swing_fraction
    phase, offsets, swing = gs.phase, gp.offsets, gs.swing.tolist()
    for i in range(6):
        if swing[i] and i != gp.failed_leg:
            lam = (phase - offsets[i]) % 1.0
            u[i] = 0.0 if lam > 1.0 - _EPS else min(1.0, lam / sw)
    return np.array(u)


def touchdown_points(gp: GaitParams, vx: float, vy: float, wz: float) -> np.ndarray:
    """(6, 3) touch-down points n + s/2 of a steady gait with this twist
    (``touchdown_point`` of every leg)."""
    t_st = gp.t_stance
    return np.array([touchdown_point(ni, vx, vy, wz, t_st) for ni in gp.neutral_list], float)


def touchdown_heights(gp: GaitParams) -> np.ndarray:
    """(6,) height (z, m) at which each foot ends its swing and stands: the z of every
    ``touchdown_point`` whatever the twist, i.e. the neutral foothold height (a view
    of ``gp.neutral``: do not write to it)."""
    return gp.neutral[:, 2]


def stance_velocity(vx: float, vy: float, wz: float, p: Sequence[float]) -> np.ndarray:
    """Velocity (3,) of a stance foot at ``p`` in the body frame: -(v + w x p)."""
    return np.array([-(vx - wz * p[1]), -(vy + wz * p[0]), 0.0])
