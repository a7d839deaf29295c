"""Swing-foot trajectories: the paper's cubic Bezier (eq. 13-18) and the semicircle baseline.

Everything is in the nominal body frame {c} (+x right, +y forward, +z up), metres,
and *time-normalised*: the curve parameter ``u`` runs from 0 at lift-off to 1 at
touch-down, linearly in time (``u = (t - t_liftoff) / T_swing``). All functions
broadcast over a leading leg axis: points ``(..., 3)``, ``u`` shape ``(...)``.

Cubic Bezier (eq. 13)::

    B(u) = (1-u)^3 P0 + 3u(1-u)^2 P1 + 3u^2(1-u) P2 + u^3 P3

``P0`` is the lift-off point and ``P3`` the touch-down point: the two ends of the
stance segment (eq. 15 and 18), so the swing starts and ends exactly there.

Height (a documented correction of eq. 16-17)
    The paper puts P1 and P2 at ``h/3`` above the ground and calls ``h`` the
    maximum height. With both inner points at height ``c`` the vertical
    component is ``3u(1-u) c`` (for P0, P3 on the ground), whose maximum, at
    u = 1/2, is ``3c/4``: ``c = h/3`` gives a peak of only ``h/4``. Here the
    inner control points sit at ``4h/3`` above the straight line P0-P3, so
    ``h`` (``cfg.gait.swing_height``) IS the true maximum clearance above the
    lift-off/touch-down line (exactly ``h`` at u = 1/2 when P0 and P3 are at the
    same height).

Horizontal control points (``control``)
    * ``"paper"`` -- eq. 16-17 generalised to an arbitrary step vector
      ``d = P3 - P0``: ``P1 = P0 + d/4``, ``P2 = P0 + 3d/4``. The foot leaves
      the ground moving *forward* at ``0.75 |d| / T_swing`` while the stance
      foot was moving backwards at body speed: the horizontal velocity jumps.
    * ``"matched"`` (default) -- ``P1 = P0 + v0 T_swing / 3`` and
      ``P2 = P3 - v3 T_swing / 3`` where ``v0`` / ``v3`` are the stance foot
      velocities (body frame) at lift-off and touch-down. Since
      ``B'(0) = 3 (P1 - P0)`` and ``B'(1) = 3 (P3 - P2)`` this makes the
      horizontal foot velocity continuous at both transitions (in the world
      frame the foot is at rest when it leaves and when it lands: no scuffing,
      no impact shear) -- the smooth stance-to-swing transition the paper
      claims for the Bezier swing. The price is a small overshoot behind the
      lift-off point and ahead of the touch-down point (about ``0.1 |d|`` for a
      tripod gait).
    The vertical velocity at lift-off/touch-down is ``4h / T_swing`` in both
    modes (a cubic cannot reach height h with zero vertical slope at both ends).

Semicircle baseline (``semicircle``)
    The "traditional" swing: a half-ellipse over the step, horizontal
    semi-axis ``|d|/2`` and vertical semi-axis ``h``, traversed at constant
    angular rate (``theta = pi u``). With ``h = |d|/2`` it is the classic
    semicircle; a half-ellipse of height ``h`` is used so both swings have the
    same clearance and the comparison isolates the curve shape. Its horizontal
    velocity is zero at both ends in the body frame (so it jumps from the
    stance velocity ``-v`` to 0) and its vertical velocity is ``pi h / T_swing``:
    the abrupt stance/swing transition the paper describes.
"""
import math

import numpy as np

#: height of the inner Bezier control points, in units of the swing height h
INNER_HEIGHT = 4.0 / 3.0
CONTROL_MODES = ("matched", "paper")


def cubic(p0: np.ndarray, p1: np.ndarray, p2: np.ndarray, p3: np.ndarray,
          u: np.ndarray) -> np.ndarray:
    """Eq. 13: cubic Bezier at parameter ``u`` (broadcast over leading axes)."""
    u = np.asarray(u, float)[..., None]
    w = 1.0 - u
    return (w * w * w) * p0 + (3.0 * u * w * w) * p1 + (3.0 * u * u * w) * p2 + (u * u * u) * p3


def cubic_derivative(p0: np.ndarray, p1: np.ndarray, p2: np.ndarray, p3: np.ndarray,
                     u: np.ndarray) -> np.ndarray:
    """dB/du (divide by the swing duration for a velocity)."""
    u = np.asarray(u, float)[..., None]
    w = 1.0 - u
    return 3.0 * (w * w * (p1 - p0) + 2.0 * u * w * (p2 - p1) + u * u * (p3 - p2))


def control_points(p0: np.ndarray, p3: np.ndarray, h: float, t_swing: float,
                   v0: np.ndarray = None, v3: np.ndarray = None, control: str = "matched"):
    """(P1, P2) for a swing from ``p0`` to ``p3`` with true peak clearance ``h``.

    v0, v3 -- stance foot velocities (body frame, m/s, only x and y are used) at
              lift-off and touch-down; required for ``control="matched"``.
    """
    p0 = np.asarray(p0, float)
    p3 = np.asarray(p3, float)
    if control == "matched":
        if v0 is None or v3 is None:
            raise ValueError("control='matched' needs the stance velocities v0 and v3")
        k = t_swing / 3.0
        p1 = p0 + k * _horizontal(v0, p0.shape)
        p2 = p3 - k * _horizontal(v3, p3.shape)
    elif control == "paper":
        d = p3 - p0
        p1 = p0 + 0.25 * d
        p2 = p0 + 0.75 * d
    else:
        raise ValueError("unknown Bezier control %r (expected one of %s)"
                         % (control, ", ".join(CONTROL_MODES)))
    # Inner points 4h/3 above the chord P0-P3 (at u = 1/3, 2/3): the vertical
    # offset from the chord is then 4 u (1-u) h, exactly h at u = 1/2.
    z0, z3 = p0[..., 2], p3[..., 2]
    p1[..., 2] = z0 + (z3 - z0) * (1.0 / 3.0) + INNER_HEIGHT * h
    p2[..., 2] = z0 + (z3 - z0) * (2.0 / 3.0) + INNER_HEIGHT * h
    return p1, p2


def _horizontal(v, shape) -> np.ndarray:
    v = np.broadcast_to(np.asarray(v, float), shape).copy()
    v[..., 2] = 0.0
    return v


def swing_bezier(p0: np.ndarray, p3: np.ndarray, h: float, u: np.ndarray, t_swing: float = 1.0,
                 v0: np.ndarray = None, v3: np.ndarray = None,
                 control: str = "matched") -> np.ndarray:
    """Bezier swing foot position at normalised time ``u`` in [0, 1]."""
    p1, p2 = control_points(p0, p3, h, t_swing, v0, v3, control)
    return cubic(np.asarray(p0, float), p1, p2, np.asarray(p3, float), u)


def swing_semicircle(p0: np.ndarray, p3: np.ndarray, h: float, u: np.ndarray) -> np.ndarray:
    """Baseline half-ellipse swing (semi-axes |P3-P0|/2 and h) at normalised time ``u``."""
    p0 = np.asarray(p0, float)
    p3 = np.asarray(p3, float)
    u = np.asarray(u, float)
    th = math.pi * u
    a = (0.5 * (1.0 - np.cos(th)))[..., None]
    out = p0 + (p3 - p0) * a
    out[..., 2] = p0[..., 2] + (p3[..., 2] - p0[..., 2]) * u + h * np.sin(th)
    return out
