"""Robot configuration: load, validate, and expose as typed immutable objects.

``load_robot_config(path)`` reads a YAML file (``config/muto.yaml`` by
default), checks every field against the schema below and returns a frozen
``RobotConfig``. Every problem is reported at once, one line each, naming the
file, the key path and what was expected -- ``ConfigError`` carries them.

Inside the objects all lengths are metres and all angles radians (the YAML
uses mm / deg for people); arrays are read-only numpy arrays.

This module is the only place in ``firmware_py`` that touches a file, and only
in ``load_robot_config``; ``parse_robot_config`` works on an in-memory dict.
"""
import math
import os
from dataclasses import dataclass, field, fields, replace
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

import numpy as np
import yaml

from . import safeyaml
from .schema import Bool, Int, Map, Num, Seq, Str, validate

LEG_COUNT = 6
JOINTS = ("coxa", "femur", "tibia")
LEG_NAMES_DEFAULT = ("RF", "RM", "RR", "LR", "LM", "LF")


class ConfigError(ValueError):
    """A configuration file is invalid; ``problems`` lists one message per fault."""

    def __init__(self, source: str, problems: List[str]):
        self.source = source
        self.problems = list(problems)
        lines = ["%s: invalid robot configuration (%d problem%s)"
                 % (source, len(problems), "" if len(problems) == 1 else "s")]
        lines += ["  - %s" % p for p in problems]
        super().__init__("\n".join(lines))


def default_config_path() -> str:
    """The packaged ``config/muto.yaml``."""
    from hexapod import config as config_pkg  # the config/ folder, as a package
    return os.path.join(os.path.dirname(os.path.abspath(config_pkg.__file__)), "muto.yaml")


# --------------------------------------------------------------------------- declarations
#
# Every setting is declared once, as a field of its section's dataclass:
# ``setting(yaml_key, spec, default, scale)``. The YAML schema (``SCHEMA``) and the
# builder (``_build_section``) are generated from these declarations, so the key,
# its check, its default (optional keys only) and its unit conversion cannot
# disagree. Units: the YAML uses mm / deg for people (the key names say so); the
# objects hold metres and radians.

_REQUIRED = object()
MM = 1e-3
DEG = math.pi / 180.0
POSTURE_CONTROLLERS = ("fuzzy", "baseline", "off")
SWINGS = ("bezier", "semicircle")
GAITS = ("tripod", "wave", "ripple")


def setting(key: str, spec: Any, default: Any = _REQUIRED, scale: Optional[float] = None,
            build: Optional[Callable[..., Any]] = None, whole: bool = False) -> Any:
    """A dataclass field read from YAML ``key`` (dotted: a nested mapping), checked by
    ``spec``; optional with ``default`` (in YAML units); multiplied by ``scale`` or
    converted by ``build(value)`` (``whole``: ``build(value, section)``, for a field
    that needs its neighbours)."""
    return field(metadata={"key": key, "spec": spec, "default": default, "scale": scale,
                           "build": build, "whole": whole})


def _ro(a: Any, dtype: Any = float) -> np.ndarray:
    arr = np.array(a, dtype=dtype)
    arr.flags.writeable = False
    return arr


def _ro_scaled(scale: float) -> Callable[[Any], np.ndarray]:
    return lambda v: _ro(np.array(v, float) * scale)


def _per_leg(spec: Any) -> Seq:
    return Seq(spec, length=LEG_COUNT)


def _per_joint(item: Any) -> Map:
    return Map({j: item for j in JOINTS})


def _joint_table(scale: float) -> Callable[[Any], np.ndarray]:
    """``{coxa: [6 values], femur: ..., tibia: ...}`` -> (6, 3) read-only array."""
    return lambda v: _ro(np.array([v[j] for j in JOINTS], float).T * scale)


def _section_spec(cls: Any) -> Map:
    """The ``Map`` spec of a section dataclass, from its fields' declarations."""
    required: Dict[str, Any] = {}
    optional: Dict[str, Tuple[Any, Any]] = {}
    nested: Dict[str, Dict[str, Tuple[Any, Any]]] = {}
    for f in fields(cls):
        m = f.metadata
        if "key" not in m:
            continue
        key = m["key"]
        if "." in key:                       # e.g. posture.baseline.kp
            outer, inner = key.split(".", 1)
            nested.setdefault(outer, {})[inner] = (m["spec"], m["default"])
        elif m["default"] is _REQUIRED:
            required[key] = m["spec"]
        else:
            optional[key] = (m["spec"], m["default"])
    for outer, inner in nested.items():
        sub = Map({k: sp for k, (sp, df) in inner.items() if df is _REQUIRED},
                  {k: (sp, df) for k, (sp, df) in inner.items() if df is not _REQUIRED})
        if sub.required:
            required[outer] = sub
        else:                                # all optional: the mapping may be left out
            optional[outer] = (sub, sub.check({}, outer, []))
    return Map(required, optional)


def _build_section(cls: Any, d: Dict[str, Any], **extra: Any) -> Any:
    """A section dataclass from its validated YAML mapping (``extra``: derived fields)."""
    kw: Dict[str, Any] = dict(extra)
    for f in fields(cls):
        m = f.metadata
        if "key" not in m:
            continue
        v: Any = d
        for part in m["key"].split("."):
            v = v[part]
        if m["whole"]:
            v = m["build"](v, d)
        elif m["build"] is not None:
            v = m["build"](v)
        elif m["scale"] is not None:
            v = v * m["scale"]
        kw[f.name] = v
    return cls(**kw)


# --------------------------------------------------------------------------- sections

@dataclass(frozen=True)
class LegGeometry:
    index: int
    name: str
    mount: np.ndarray        # (2,) m, body frame x, y
    yaw: float               # rad, leg direction in the all-zero pose, CCW from +x
    hip: np.ndarray          # (3,) m, coxa rotation axis point in {c}


_LEG_SPEC = Map({
    "name": Str(),
    "mount_mm": Seq(Num(lo=-1000, hi=1000), length=2),
    "yaw_deg": Num(lo=-180, hi=360),
})


@dataclass(frozen=True)
class Geometry:
    coxa_axis_offset: float = setting("coxa_axis_offset_mm", Num(lo=0), scale=MM)
    coxa: float = setting("coxa_mm", Num(gt=0), scale=MM)          # L1 in the paper
    femur: float = setting("femur_mm", Num(gt=0), scale=MM)        # L2
    tibia: float = setting("tibia_mm", Num(gt=0), scale=MM)        # L3
    foot_radius: float = setting("foot_radius_mm", Num(gt=0, lt=50), scale=MM)
    legs: Tuple[LegGeometry, ...] = setting("legs", Seq(_LEG_SPEC, length=LEG_COUNT),
                                            build=lambda v, g: _legs(v, g), whole=True)

    @property
    def hips(self) -> np.ndarray:
        """(6, 3) coxa axis points in {c}."""
        return np.array([leg.hip for leg in self.legs])

    @property
    def yaws(self) -> np.ndarray:
        return np.array([leg.yaw for leg in self.legs])


def _legs(legs: Sequence[Dict[str, Any]], geometry: Dict[str, Any]) -> Tuple[LegGeometry, ...]:
    """The legs, their hips at the coxa axis offset along the leg yaw."""
    out = []
    for i, leg in enumerate(legs):
        yaw = leg["yaw_deg"] * DEG
        mount = np.array(leg["mount_mm"], float) * MM
        hip = np.array([mount[0] + geometry["coxa_axis_offset_mm"] * MM * math.cos(yaw),
                        mount[1] + geometry["coxa_axis_offset_mm"] * MM * math.sin(yaw), 0.0])
        out.append(LegGeometry(index=i, name=leg["name"], mount=_ro(mount), yaw=yaw,
                               hip=_ro(hip)))
    return tuple(out)


@dataclass(frozen=True)
class ServoConfig:
    ids: np.ndarray = setting("ids", _per_leg(Seq(Int(lo=1, hi=253), length=3)),
                              build=lambda v: _ro(v, int))                      # (6, 3)
    sign: np.ndarray = setting("sign", _per_joint(_per_leg(Int(lo=-1, hi=1))),
                               build=_joint_table(1.0))                         # (6, 3) +-1
    zero: np.ndarray = setting("zero_deg", _per_joint(_per_leg(Num(lo=-90, hi=90))),
                               build=_joint_table(DEG))                         # (6, 3) rad
    command_range: Tuple[float, float] = setting(
        "command_range_deg", Seq(Num(lo=-180, hi=180), length=2),
        build=lambda v: (v[0] * DEG, v[1] * DEG))                              # rad
    resolution: float = setting("resolution_deg", Num(gt=0, hi=10), scale=DEG)  # rad
    stall_torque: float = setting("stall_torque_nm", Num(gt=0, hi=100))         # N.m
    no_load_speed: float = setting("no_load_speed_dps", Num(gt=0, hi=5000), scale=DEG)


@dataclass(frozen=True)
class ImuConfig:
    chip_to_body: np.ndarray = setting(                # (3, 3) rows = body axes in chip axes
        "chip_to_body", Seq(Seq(Num(lo=-1, hi=1), length=3), length=3), build=_ro)
    rate_hz: float = setting("rate_hz", Num(gt=0, hi=10000))
    accel_range_g: int = setting("accel_range_g", Int(lo=2, hi=16))
    gyro_range_dps: int = setting("gyro_range_dps", Int(lo=250, hi=2000))


@dataclass(frozen=True)
class MassConfig:
    body: float = setting("body_kg", Num(gt=0, hi=50))
    coxa: float = setting("coxa_kg", Num(gt=0, hi=5))
    femur: float = setting("femur_kg", Num(gt=0, hi=5))
    tibia: float = setting("tibia_kg", Num(gt=0, hi=5))
    body_size: np.ndarray = setting("body_size_mm", Seq(Num(gt=0, hi=2000), length=3),
                                    build=_ro_scaled(MM))                   # (3,) m
    cog_offset: np.ndarray = setting("cog_offset_mm", Seq(Num(lo=-500, hi=500), length=3),
                                     build=_ro_scaled(MM))                  # (3,) m in {c}

    @property
    def total(self) -> float:
        return self.body + LEG_COUNT * (self.coxa + self.femur + self.tibia)


@dataclass(frozen=True)
class GaitConfig:
    """The gait (firmware_py/gait.py, bezier.py); SI units."""
    type: str = setting("type", Str(GAITS))
    swing: str = setting("swing", Str(SWINGS))
    period: float = setting("period_s", Num(gt=0, hi=30))                 # s
    duty_factor: float = setting("duty_factor", Num(gt=0, lt=1))
    swing_height: float = setting("swing_height_mm", Num(gt=0, hi=200), scale=MM)
    max_stride: float = setting("max_stride_mm", Num(gt=0, hi=300), scale=MM)
    max_speed: float = setting("max_speed_mps", Num(gt=0, hi=2))          # m/s
    max_yaw_rate: float = setting("max_yaw_rate_dps", Num(gt=0, hi=360), scale=DEG)
    accel: float = setting("accel_mps2", Num(gt=0, hi=10))                # m/s^2
    bezier_control: str = setting("bezier_control", Str(("matched", "paper")), "matched")
    yaw_accel: float = setting("yaw_accel_dps2", Num(gt=0, hi=3600), 60.0, scale=DEG)
    failed_leg: int = setting("failed_leg", Int(lo=-1, hi=5), -1)  # -1 none: five-leg gait
    five_leg_shift: float = setting("five_leg_shift_mm", Num(lo=0, hi=200), 20.0, scale=MM)
    five_leg_park_lift: float = setting("five_leg_park_lift_mm", Num(lo=0, hi=200), 60.0,
                                        scale=MM)
    stance_height: float = setting("stance_height_mm", Num(lo=0, hi=500), 0.0, scale=MM)
    min_swing_time: float = setting("min_swing_time_s", Num(lo=0, hi=10), 0.3)
    heading_hold_gain: float = setting("heading_hold_gain", Num(lo=0, hi=100), 1.0)  # 1/s
    stop_in_place_pitch: float = setting("stop_in_place_pitch_deg", Num(lo=0, hi=90), 10.0,
                                         scale=DEG)   # roof pitch: stops set the feet down


@dataclass(frozen=True)
class LoopConfig:
    """Control rate and state machine settings (controller.py, modes.py); SI units."""
    # the servo bus carries one 18-joint update per tick (~3.5 ms at 115200 baud)
    rate_hz: float = setting("rate_hz", Num(lo=10, hi=200))
    stand_joint_speed: float = setting("stand_joint_speed_dps", Num(gt=0, hi=1000), 60.0,
                                       scale=DEG)              # rad/s, stand-up / sit ramps
    sit_ride_height: float = setting("sit_ride_height_mm", Num(gt=0, hi=500), 30.0, scale=MM)
    crouch_drop: float = setting("crouch_drop_mm", Num(lo=0, hi=200), 10.0, scale=MM)
    calibration_timeout: float = setting("calibration_timeout_s", Num(gt=0, hi=600), 10.0)
    command_ttl: float = setting("command_ttl_s", Num(gt=0, hi=2), 0.5)
    command_ttl_max: float = setting("command_ttl_max_s", Num(gt=0, hi=2), 1.0)
    require_joint_readback: bool = setting("require_joint_readback", Bool(), True)
    readback_interval: float = setting("readback_interval_s", Num(gt=0, hi=60), 0.25)
    readback_max_age: float = setting("readback_max_age_s", Num(gt=0, hi=60), 1.0)
    imu_stale: float = setting("imu_stale_s", Num(gt=0, hi=0.5), 0.1)
    compensation_overflow: str = setting("compensation_overflow", Str(("clip", "shift")),
                                         "shift")                  # see body_pose.py
    # sitting down on a roof steeper than this: in place, torque kept (modes.py)
    sit_torque_off_max_pitch: float = setting("sit_torque_off_max_pitch_deg", Num(lo=0, hi=60),
                                              3.0, scale=DEG)
    sit_in_place_drop: float = setting("sit_in_place_drop_mm", Num(lo=0, hi=200), 0.0, scale=MM)


@dataclass(frozen=True)
class TouchdownConfig:
    """Touch-down detection with foot contact sensors (firmware_py/touchdown.py uses this
    directly as its parameters); SI. The section is optional: absent = disabled."""
    enabled: bool = setting("enabled", Bool(), False)
    search_speed: float = setting("search_speed_mps", Num(gt=0, hi=1), 0.1)
    max_depth: float = setting("max_depth_mm", Num(gt=0, hi=300), 55.0, scale=MM)
    reach: float = setting("reach_mm", Num(gt=0, hi=200), 40.0, scale=MM)
    max_rise: float = setting("max_rise_mm", Num(gt=0, hi=200), 30.0, scale=MM)
    retreat: float = setting("retreat_mm", Num(lo=0, hi=100), 50.0, scale=MM)
    accept_from: float = setting("accept_from", Num(lo=0, hi=1), 0.5)
    level_rate: float = setting("level_rate_mps", Num(lo=0, hi=1), 0.05)
    stop_on_missing: bool = setting("on_missing", Str(("stop", "continue")), "stop",
                                    build=lambda v: v == "stop")
    level_to_probe: bool = setting("level_to_probe", Bool(), False)
    range_margin: float = setting("range_margin_mm", Num(lo=0, hi=50), 5.0, scale=MM)
    limit_wait: float = setting("limit_wait_s", Num(lo=0, hi=1), 0.2)
    hold_check: float = setting("hold_check_s", Num(lo=0, hi=2), 0.2)
    hold_open: float = setting("hold_open_s", Num(gt=0, hi=2), 0.17)
    back_speed: float = setting("back_speed_mps", Num(gt=0, hi=2), 0.3)
    fault_ticks: int = setting("fault_ticks", Int(lo=1, hi=100000), 5)


@dataclass(frozen=True)
class GroundModelConfig:
    """The ground model (firmware_py/ground_model.py): facets of felt ground that tell the
    feet where to land; needs ``touchdown.enabled`` (foot contact sensors). SI. The
    section is optional: absent = disabled (every foot on the plane, as the paper)."""
    enabled: bool = setting("enabled", Bool(), False)
    facet_tol: float = setting("facet_tol_mm", Num(gt=0, hi=50), 8.0, scale=MM)
    replace_radius: float = setting("replace_radius_mm", Num(lo=0, hi=200), 30.0, scale=MM)
    blend_band: float = setting("blend_band_mm", Num(lo=0, hi=500), 60.0, scale=MM)
    prior_weight: float = setting("prior_weight", Num(gt=0, hi=100), 0.1)
    memory: int = setting("memory", Int(lo=6, hi=1000), 48)
    forget_distance: float = setting("forget_distance_m", Num(gt=0, hi=10), 0.8)
    gap: float = setting("gap_s", Num(gt=0, hi=10), 0.1)
    relocalize_gain: float = setting("relocalize_gain", Num(lo=0, hi=1), 0.5)
    level_rate: float = setting("level_rate_mps", Num(lo=0, hi=1), 0.1)
    level_ahead: bool = setting("level_ahead", Bool(), True)
    max_crease: float = setting("max_crease_deg", Num(gt=0, hi=90), 40.0, scale=DEG)
    crease_slow: float = setting("crease_slow_deg", Num(gt=0, hi=90), 15.0, scale=DEG)
    crease_speed: float = setting("crease_speed", Num(gt=0, hi=1), 1.0)
    ahead_margin: float = setting("ahead_margin_mm", Num(lo=0, hi=300), 50.0, scale=MM)
    rise_until: float = setting("rise_until", Num(lo=0, hi=1), 0.4)
    drop_from: float = setting("drop_from", Num(lo=0, lt=1), 0.5)
    swing_rate: float = setting("swing_rate_mps", Num(gt=0, hi=2), 0.3)


@dataclass(frozen=True)
class SimConfig:
    """How the simulator (sim_hal/) models what the robot's data sheets do not say: the
    foot contact, the servo's lost motion and supply, the bus timing, the IMU's errors
    and position, the mass distribution. The robot never reads it. Optional section:
    absent = every key at its default. Each default's argument: docs/simulation.md
    "Fidelity parameters"; SI units inside."""
    # contact (MuJoCo solref / solimp of every geom pair)
    contact_timeconst: float = setting("contact_timeconst_s", Num(gt=0, hi=1), 0.01)
    contact_dampratio: float = setting("contact_dampratio", Num(gt=0, hi=10), 1.0)
    contact_solimp: Tuple[float, ...] = setting(
        "contact_solimp", Seq(Num(gt=0, lt=1), length=3), [0.9, 0.95, 0.001],
        build=lambda v: tuple(float(x) for x in v))
    # MuJoCo's noslip post-solver: static friction holds (0 = off: a loaded foot creeps)
    contact_noslip_iterations: int = setting("contact_noslip_iterations", Int(lo=0, hi=1000), 10)
    # servo
    servo_saturation_error: float = setting("servo_saturation_error_deg", Num(gt=0, hi=90),
                                            5.0, scale=DEG)       # P gain: stall at this error
    servo_deadband: float = setting("servo_deadband_deg", Num(lo=0, hi=10), 0.1,
                                    scale=DEG)                    # half width, no drive inside
    servo_backlash: float = setting("servo_backlash_deg", Num(lo=0, hi=10), 1.0,
                                    scale=DEG)                    # total free play
    servo_armature: float = setting("servo_armature_kgm2", Num(gt=0, hi=1), 0.003)
    servo_frictionloss: float = setting("servo_frictionloss_nm", Num(lo=0, hi=10), 0.03)
    servo_rated_voltage: float = setting("servo_rated_voltage_v", Num(gt=0, hi=50), 7.4)
    servo_stall_current: float = setting("servo_stall_current_a", Num(lo=0, hi=50), 2.5)
    servo_mass: float = setting("servo_mass_kg", Num(lo=0, hi=1), 0.05)
    servo_masses_at_joints: bool = setting("servo_masses_at_joints", Bool(), True)
    mass_scale: float = setting("mass_scale", Num(gt=0, hi=10), 1.0)
    # supply
    battery_voltage: float = setting("battery_open_circuit_v", Num(gt=0, hi=50), 7.8)
    battery_resistance: float = setting("battery_resistance_ohm", Num(lo=0, hi=10), 0.15)
    idle_current: float = setting("idle_current_a", Num(lo=0, hi=50), 0.8)
    # bus: host write -> servo set point
    bus_latency: float = setting("bus_latency_ms", Num(lo=0, hi=1000), 12.0, scale=MM)
    bus_jitter: float = setting("bus_jitter_ms", Num(lo=0, hi=1000), 4.0, scale=MM)
    # IMU (ICM-20948): per-run errors drawn from the seed, and where it sits
    imu_position: np.ndarray = setting("imu_position_mm", Seq(Num(lo=-500, hi=500), length=3),
                                       [0.0, -20.0, 45.0], build=_ro_scaled(MM))  # in {c}
    imu_accel_bias: float = setting("imu_accel_bias_mg", Num(lo=0, hi=1000), 10.0,
                                    scale=9.80665e-3)             # std per axis, m/s^2
    imu_accel_scale: float = setting("imu_accel_scale", Num(lo=0, hi=0.5), 0.005)
    imu_gyro_scale: float = setting("imu_gyro_scale", Num(lo=0, hi=0.5), 0.01)
    imu_misalignment: float = setting("imu_misalignment_deg", Num(lo=0, hi=20), 0.5,
                                      scale=DEG)                  # std per axis


@dataclass(frozen=True)
class SupervisorConfig:
    """Fault thresholds (firmware_py/supervisor.py); SI units."""
    # body tilt relative to the support plane (the stance feet; slope.py)
    tilt_crouch: float = setting("tilt_crouch_deg", Num(gt=0, hi=60), 30.0, scale=DEG)
    tilt_sit: float = setting("tilt_sit_deg", Num(gt=0, hi=60), 40.0, scale=DEG)
    # the support plane against gravity: the estimated roof pitch (slope.py)
    rated_pitch: float = setting("rated_pitch_deg", Num(gt=0, hi=60), 32.0, scale=DEG)
    rated_pitch_ticks: int = setting("rated_pitch_ticks", Int(lo=1, hi=1000), 50)  # filter
    rated_turn_pitch: float = setting("rated_turn_pitch_deg", Num(gt=0, hi=60), 4.0,
                                      scale=DEG)       # beyond: no turning ("slope_turn")
    rated_across_pitch: float = setting("rated_across_pitch_deg", Num(gt=0, hi=60), 8.0,
                                        scale=DEG)     # beyond: no walk across ("slope_across")
    slope_sit: float = setting("slope_sit_deg", Num(gt=0, hi=80), 45.0, scale=DEG)
    # slip detection (slip.py): velocity filter time constant, residual travel window, limit
    slip_tau: float = setting("slip_tau_s", Num(gt=0, hi=10), 0.2)
    slip_bias: float = setting("slip_bias_s", Num(gt=0, hi=60), 1.0)
    slip_window: float = setting("slip_window_s", Num(gt=0, hi=10), 0.5)
    slip_distance: float = setting("slip_distance_mm", Num(gt=0, hi=1000), 80.0, scale=MM)
    slip_distance_still: float = setting("slip_distance_still_mm", Num(gt=0, hi=1000), 15.0,
                                         scale=MM)
    margin_min: float = setting("margin_min_mm", Num(lo=-100, hi=200), 0.0, scale=MM)
    margin_ticks: int = setting("margin_ticks", Int(lo=1, hi=100), 5)
    ik_fault_ticks: int = setting("ik_fault_ticks", Int(lo=1, hi=100), 5)
    imu_fault_ticks: int = setting("imu_fault_ticks", Int(lo=1, hi=100), 5)
    bus_fault_ticks: int = setting("bus_fault_ticks", Int(lo=1, hi=100), 3)
    # V; 2S LiPo (the Muto pack): 3.0-4.2 V per cell, so 6.0 V is the least that protects it
    battery_low: float = setting("battery_low_v", Num(lo=6.0, hi=8.4), 6.6)
    battery_ticks: int = setting("battery_ticks", Int(lo=1, hi=2000), 100)
    battery_unknown_ticks: int = setting("battery_unknown_ticks", Int(lo=1, hi=6000), 1000)
    # joint read-back on the feet (the robot service): a leg this far from its targets
    # in this many more read-backs than it was on target ignores its frames ("tracking");
    # the servos lag their targets by a few degrees at gait speeds (VERIFY ON ROBOT)
    tracking_tol: float = setting("tracking_tol_deg", Num(gt=0, hi=90), 15.0, scale=DEG)
    tracking_reads: int = setting("tracking_reads", Int(lo=1, hi=20), 3)


_LEVELS = Map({k: Seq(Num(lo=0, hi=100), length=4) for k in ("kp_x", "kp_y", "kd_x", "kd_y")})


@dataclass(frozen=True)
class PostureConfig:
    """Posture control (posture.py, fuzzy.py: tables 2-3); SI units."""
    controller: str = setting("controller", Str(POSTURE_CONTROLLERS))
    levels: Dict[str, Tuple[float, float, float, float]] = setting(
        "levels", _LEVELS, build=lambda v: {k: tuple(float(x) for x in row)
                                            for k, row in v.items()})
    rules: np.ndarray = setting(       # (5, 5) int levels 1..4, rows = error rate, cols = error
        "rules", Seq(Seq(Int(lo=1, hi=4), length=5), length=5), build=lambda v: _ro(v, int))
    error_range: float = setting("error_range_mm", Num(gt=0, hi=1000), scale=MM)      # m
    rate_range: float = setting("rate_range_mmps", Num(gt=0, hi=10000), scale=MM)     # m/s
    max_compensation: float = setting("max_compensation_deg", Num(gt=0, hi=45), scale=DEG)
    baseline_kp: float = setting("baseline.kp", Num(lo=0, hi=100))
    baseline_kd: float = setting("baseline.kd", Num(lo=0, hi=100))
    law: str = setting("law", Str(("incremental", "positional")), "incremental")
    pairing: str = setting("pairing", Str(("own_axis", "cross_axis")), "own_axis")
    ideal_cog: str = setting("ideal_cog", Str(("nominal", "footprint", "stance")), "nominal")
    pivot: str = setting("pivot", Str(("ground", "body")), "ground")
    derivative_cutoff_hz: float = setting("derivative_cutoff_hz", Num(gt=0, hi=1000), 5.0)
    max_rate: float = setting("max_rate_dps", Num(gt=0, hi=1000), 30.0, scale=DEG)  # rad/s
    # standing still: the applied compensation follows its target only once it is this
    # far off (body_pose.py: joint dither lets the feet creep down a steep roof)
    hold_deadband: float = setting("hold_deadband_deg", Num(lo=0, hi=10), 1.0, scale=DEG)


@dataclass(frozen=True)
class AttitudeConfig:
    """Mahony filter settings (firmware_py/attitude.py); SI units."""
    kp: float = setting("kp", Num(lo=0, hi=100), 1.0)              # 1/s
    ki: float = setting("ki", Num(lo=0, hi=100), 0.02)             # 1/s^2
    calibration_time: float = setting("calibration_time_s", Num(gt=0, hi=600), 2.0)
    still_gyro: float = setting("still_gyro_dps", Num(gt=0, hi=100), 2.0, scale=DEG)
    still_accel: float = setting("still_accel_mps2", Num(gt=0, hi=20), 0.3)
    accel_reject: float = setting("accel_reject", Num(gt=0, hi=10), 0.15)
    converge_tol: float = setting("converge_tol_deg", Num(gt=0, hi=45), 1.0, scale=DEG)
    converge_time: float = setting("converge_time_s", Num(lo=0, hi=60), 0.5)
    use_mag: bool = setting("use_mag", Bool(), False)
    mag_kp: float = setting("mag_kp", Num(lo=0, hi=100), 0.5)      # 1/s


@dataclass(frozen=True)
class BoardConfig:
    """The Muto baseboard link (drivers/muto_board.py)."""
    port: str = setting("port", Str())
    baudrate: int = setting("baudrate", Int(lo=1200, hi=4000000))
    write_timeout: float = setting("write_timeout_s", Num(gt=0, hi=10))
    read_timeout: float = setting("read_timeout_s", Num(gt=0, hi=10))
    inter_frame_gap: float = setting("inter_frame_gap_s", Num(lo=0, hi=1))
    torque_all_id: int = setting("torque_all_id", Int(lo=0, hi=255))
    time_unit: float = setting("time_unit_s", Num(gt=0, hi=1))
    low_latency: bool = setting("low_latency", Bool())
    # who applies the 0x28 calibration offsets ("board": stored on and applied by the
    # board; "host": by us), their unit (VERIFY ON ROBOT), and the minimum time between
    # reconnect attempts after the USB device vanished
    offset_mode: str = setting("offset_mode", Str(("board", "host")), "board")
    offset_unit_deg: float = setting("offset_unit_deg", Num(gt=0, hi=1), 0.088)
    reconnect_interval: float = setting("reconnect_interval_s", Num(gt=0, hi=60), 0.5)


@dataclass(frozen=True)
class ImuHardwareConfig:
    chip: str = setting("chip", Str(("icm20948", "mpu9250")))
    i2c_bus: int = setting("i2c_bus", Int(lo=0, hi=255))
    address: int = setting("address", Int(lo=0x08, hi=0x77))
    retries: int = setting("retries", Int(lo=0, hi=100))
    dlpf_hz: float = setting("dlpf_hz", Num(gt=0, hi=1000))


_FOOT_WIRING = Seq(Map({"chip": Int(lo=0, hi=7), "channel": Int(lo=0, hi=15)},
                       optional={"nc_channel": (Int(lo=0, hi=15), None)}), length=LEG_COUNT)
#: default wiring (chip, channel, normally-closed channel) per foot: FSRs on two ADCs ...
FSR_DEFAULT_WIRING = ((0, 0, None), (0, 1, None), (0, 2, None), (1, 0, None), (1, 1, None),
                      (1, 2, None))
#: ... switches on one expander, NO contacts on GPA0-5, NC contacts on GPB0-5
SWITCH_DEFAULT_WIRING = tuple((0, i, 8 + i) for i in range(LEG_COUNT))
ADS1115_RATES = (8, 16, 32, 64, 128, 250, 475, 860)
ADS1015_RATES = (128, 250, 490, 920, 1600, 2400, 3300)
ADS_FULL_SCALES = (6.144, 4.096, 2.048, 1.024, 0.512, 0.256)


def _foot_wiring(feet: Any, section: Dict[str, Any]) -> Tuple[Tuple[int, int, Optional[int]], ...]:
    if feet is None:
        return SWITCH_DEFAULT_WIRING if section["kind"] == "switch" else FSR_DEFAULT_WIRING
    return tuple((int(f["chip"]), int(f["channel"]), f.get("nc_channel")) for f in feet)


@dataclass(frozen=True)
class FootSensorsConfig:
    """Foot sensors on I2C (``foot_sensors:``; drivers/foot_sensors.py); SI units.

    ``wiring[i]`` = (chip, channel, normally-closed channel or None) of foot i:
    chip = ADC index in ``fsr.addresses`` (switch: 0), channel = ADC input 0-3 |
    expander pin 0-15 (GPA0-7 = 0-7, GPB0-7 = 8-15). FSR fields apply to ``kind:
    fsr``, switch fields to ``kind: switch``. The section is optional: absent = none.
    """
    kind: str = setting("kind", Str(("none", "fsr", "switch")), "none")
    i2c_bus: int = setting("i2c_bus", Int(lo=0, hi=255), 1)
    retries: int = setting("retries", Int(lo=0, hi=100), 2)     # per I2C transaction
    stale: float = setting("stale_s", Num(gt=0, hi=10), 0.05)  # s, older sample = a fault
    wiring: Tuple[Tuple[int, int, Optional[int]], ...] = setting(
        "feet", _FOOT_WIRING, None, build=_foot_wiring, whole=True)
    # FSR + ADS1115/ADS1015; divider: supply -- FSR (|| bleed) -- ADC input -- divider -- GND
    adc_chip: str = setting("fsr.chip", Str(("ads1115", "ads1015")), "ads1115")
    adc_addresses: Tuple[int, ...] = setting(
        "fsr.addresses", Seq(Int(lo=0x48, hi=0x4B), min_length=1), [0x48, 0x49],
        build=lambda v: tuple(int(a) for a in v))
    data_rate: int = setting("fsr.data_rate_sps", Int(lo=8, hi=3300), 860)      # samples/s
    full_scale: float = setting("fsr.full_scale_v", Num(gt=0, hi=6.144), 4.096,
                                build=float)                                    # V, PGA range
    sampler: str = setting("fsr.sampler", Str(("background", "foreground")), "background")
    sample_rate: float = setting("fsr.sample_hz", Num(gt=0, hi=1000), 100.0)  # rounds per s
    conversion_timeout: float = setting("fsr.conversion_timeout_s", Num(gt=0, hi=1), 0.01)
    supply: float = setting("fsr.supply_v", Num(gt=0, hi=6), 3.3)           # V
    divider_ohm: float = setting("fsr.divider_ohm", Num(gt=0, hi=1e7), 10000.0)
    bleed_ohm: float = setting("fsr.bleed_ohm", Num(gt=0, hi=1e9), 470000.0)
    # FSR characteristic R = k_ohm * F^-exponent (F in N), open below dead_band_n
    k_ohm: float = setting("fsr.k_ohm", Num(gt=0, hi=1e7), 10000.0)
    exponent: float = setting("fsr.exponent", Num(gt=0.1, hi=3), 0.9)
    dead_band: float = setting("fsr.dead_band_n", Num(lo=0, hi=10), 0.2)     # N
    max_force: float = setting("fsr.max_force_n", Num(gt=0, hi=1000), 60.0)  # N, clipped
    open_v: float = setting("fsr.open_v", Num(lo=0, hi=6), 0.03)     # V, below: disconnected
    short_v: float = setting("fsr.short_v", Num(gt=0, hi=6), 3.2)    # V, above: shorted
    # contact: on at the calibrated threshold, off below threshold * (1 - hysteresis)
    threshold: float = setting("fsr.threshold_n", Num(gt=0, hi=1000), 1.0)
    hysteresis: float = setting("fsr.hysteresis", Num(lo=0, lt=1), 0.3)
    threshold_fraction: float = setting("fsr.threshold_fraction", Num(gt=0, lt=1), 0.3)
    min_separation: float = setting("fsr.min_separation_n", Num(gt=0, hi=1000), 0.5)
    # switches + MCP23017
    gpio_address: int = setting("switch.address", Int(lo=0x20, hi=0x27), 0x20)
    active_low: bool = setting("switch.active_low", Bool(), True)   # closed pulls to GND
    pullups: bool = setting("switch.pullups", Bool(), True)         # the expander's 100 k
    debounce_reads: int = setting("switch.debounce_reads", Int(lo=1, hi=100), 2)
    verify_every: int = setting("switch.verify_every", Int(lo=0, hi=100000), 100)

    @property
    def enabled(self) -> bool:
        return self.kind != "none"

    @property
    def channels(self) -> Tuple[Tuple[int, int], ...]:
        """(chip, channel) per foot."""
        return tuple((c, ch) for c, ch, _ in self.wiring)

    @property
    def nc_channels(self) -> Tuple[Optional[int], ...]:
        """The changeover switch's normally-closed pin per foot (None: none)."""
        return tuple(nc for _, _, nc in self.wiring)


@dataclass(frozen=True)
class RobotConfig:
    name: str
    source: str               # file it came from (or "<dict>")
    geometry: Geometry
    joint_limits: np.ndarray  # (3, 2) rad, rows coxa/femur/tibia, cols lo/hi
    standing_pose: np.ndarray  # (3,) rad
    servos: ServoConfig
    calibration_path: str     # absolute path of the machine-written calibration file
    imu: ImuConfig
    mass: MassConfig
    gait: GaitConfig
    posture: PostureConfig
    attitude: AttitudeConfig
    board: BoardConfig
    imu_hardware: ImuHardwareConfig
    loop: LoopConfig
    supervisor: SupervisorConfig
    touchdown: TouchdownConfig
    ground_model: GroundModelConfig
    foot_sensors: FootSensorsConfig
    sim: SimConfig

    @property
    def loop_rate_hz(self) -> float:
        """Control rate, Hz (``loop.rate_hz``)."""
        return self.loop.rate_hz

    @property
    def dt(self) -> float:
        """Control period, s."""
        return 1.0 / self.loop.rate_hz

    def with_arm(self, controller: Optional[str] = None, swing: Optional[str] = None,
                 gait: Optional[str] = None) -> "RobotConfig":
        """This config with an experiment arm's choices: ``posture.controller``,
        ``gait.swing``, ``gait.type`` (None: keep the config's). ValueError for a
        value the config would not accept."""
        for name, value, allowed in (("posture.controller", controller, POSTURE_CONTROLLERS),
                                     ("gait.swing", swing, SWINGS), ("gait.type", gait, GAITS)):
            if value is not None and value not in allowed:
                raise ValueError("%s: expected one of %s, got %r"
                                 % (name, ", ".join(allowed), value))
        out = self
        if controller is not None and controller != self.posture.controller:
            out = replace(out, posture=replace(out.posture, controller=controller))
        g = out.gait
        if (swing is not None and swing != g.swing) or (gait is not None and gait != g.type):
            out = replace(out, gait=replace(g, swing=swing or g.swing, type=gait or g.type))
        return out

    def with_foot_sensors(self, **changes: Any) -> "RobotConfig":
        """This config with ``foot_sensors`` fields changed (e.g. ``kind="fsr"``)."""
        return replace(self, foot_sensors=replace(self.foot_sensors, **changes))

    def with_touchdown(self, **changes: Any) -> "RobotConfig":
        """This config with ``touchdown`` fields changed (e.g. ``enabled=True``)."""
        return replace(self, touchdown=replace(self.touchdown, **changes))

    def with_ground_model(self, **changes: Any) -> "RobotConfig":
        """This config with ``ground_model`` fields changed (e.g. ``enabled=True``)."""
        return replace(self, ground_model=replace(self.ground_model, **changes))

    def with_sim(self, **changes: Any) -> "RobotConfig":
        """This config with ``sim`` fields changed (SI units, e.g. ``bus_latency=0.02``)."""
        return replace(self, sim=replace(self.sim, **changes))

    @property
    def limits_per_joint(self) -> np.ndarray:
        """(6, 3, 2) joint limits broadcast to every leg."""
        return np.broadcast_to(self.joint_limits, (LEG_COUNT, 3, 2))


# --------------------------------------------------------------------------- schema

#: top-level YAML key -> section dataclass (its schema and builder are generated)
SECTIONS = {"geometry": Geometry, "servos": ServoConfig, "imu": ImuConfig, "mass": MassConfig,
            "loop": LoopConfig, "gait": GaitConfig, "posture": PostureConfig,
            "attitude": AttitudeConfig, "supervisor": SupervisorConfig}
#: optional sections: absent = every key at its default
OPTIONAL_SECTIONS = {"touchdown": TouchdownConfig, "ground_model": GroundModelConfig,
                     "foot_sensors": FootSensorsConfig,
                     "sim": SimConfig}
#: hardware.<key> -> section dataclass
HARDWARE_SECTIONS = {"board": BoardConfig, "imu": ImuHardwareConfig}

SCHEMA = Map(dict(
    schema_version=Int(lo=1, hi=1),
    name=Str(),
    joint_limits_deg=_per_joint(Seq(Num(lo=-180, hi=180), length=2)),
    standing_pose_deg=Seq(Num(lo=-180, hi=180), length=3),
    calibration_file=Str(),
    hardware=Map({k: _section_spec(c) for k, c in HARDWARE_SECTIONS.items()}),
    **{k: _section_spec(c) for k, c in SECTIONS.items()}),
    optional={k: (_section_spec(c), None) for k, c in OPTIONAL_SECTIONS.items()})


# --------------------------------------------------------------------------- checks

def _check_geometry(d: Dict[str, Any], errors: List[str]) -> None:
    names = [leg["name"] for leg in d["geometry"]["legs"]]
    if len(set(names)) != len(names):
        errors.append("geometry.legs: leg names must be unique, got %s" % names)
    for j in JOINTS:
        lo, hi = d["joint_limits_deg"][j]
        if not lo < hi:
            errors.append("joint_limits_deg.%s: expected [low, high] with low < high, got [%g, %g]"
                          % (j, lo, hi))
    for k, j in enumerate(JOINTS):
        lo, hi = d["joint_limits_deg"][j]
        q = d["standing_pose_deg"][k]
        if lo < hi and not lo <= q <= hi:
            errors.append("standing_pose_deg[%d]: %s angle %g is outside joint_limits_deg.%s "
                          "[%g, %g]" % (k, j, q, j, lo, hi))


def _check_servos(d: Dict[str, Any], errors: List[str]) -> None:
    seen: Dict[int, str] = {}
    for i, row in enumerate(d["servos"]["ids"]):
        for k, sid in enumerate(row):
            where = "servos.ids[%d][%d]" % (i, k)
            if sid in seen:
                errors.append("%s: servo id %d is used twice (also at %s)" % (where, sid, seen[sid]))
            else:
                seen[sid] = where
    for j in JOINTS:
        for i, s in enumerate(d["servos"]["sign"][j]):
            if s == 0:
                errors.append("servos.sign.%s[%d]: expected 1 or -1, got 0" % (j, i))
    lo, hi = d["servos"]["command_range_deg"]
    if not lo < hi:
        errors.append("servos.command_range_deg: expected [low, high] with low < high")
    m = np.array(d["imu"]["chip_to_body"], float)
    if not np.allclose(m @ m.T, np.eye(3), atol=1e-6) or np.linalg.det(m) < 0:
        errors.append("imu.chip_to_body: expected a proper rotation matrix (orthonormal rows, "
                      "determinant +1)")


def _check_loop(d: Dict[str, Any], errors: List[str]) -> None:
    lp = d["loop"]
    if lp["command_ttl_s"] > lp["command_ttl_max_s"]:
        errors.append("loop.command_ttl_s: %g s is longer than loop.command_ttl_max_s (%g s)"
                      % (lp["command_ttl_s"], lp["command_ttl_max_s"]))
    if lp["readback_interval_s"] >= lp["readback_max_age_s"]:
        errors.append("loop.readback_interval_s: %g s must be shorter than "
                      "loop.readback_max_age_s (%g s), or no read-back is ever fresh enough "
                      "to stand up" % (lp["readback_interval_s"], lp["readback_max_age_s"]))


def _check_supervisor(d: Dict[str, Any], errors: List[str]) -> None:
    """The tilt thresholds in order; every fault acts within a bounded time."""
    sv = d["supervisor"]
    if not sv["tilt_crouch_deg"] < sv["tilt_sit_deg"]:
        errors.append("supervisor.tilt_crouch_deg: %g deg must be below supervisor.tilt_sit_deg "
                      "(%g deg)" % (sv["tilt_crouch_deg"], sv["tilt_sit_deg"]))
    for key in ("rated_turn_pitch_deg", "rated_across_pitch_deg"):
        if sv[key] > sv["rated_pitch_deg"]:
            errors.append("supervisor.%s: %g deg is above supervisor.rated_pitch_deg (%g deg), "
                          "beyond which only the straight uphill walk is allowed anyway"
                          % (key, sv[key], sv["rated_pitch_deg"]))
    rate = d["loop"]["rate_hz"]
    # a fault must act within a bounded time, whatever the loop rate
    for key, limit in (("imu_fault_ticks", 0.5), ("bus_fault_ticks", 0.5),
                       ("margin_ticks", 0.5), ("ik_fault_ticks", 0.5),
                       ("rated_pitch_ticks", 2.0),
                       ("battery_ticks", 10.0), ("battery_unknown_ticks", 60.0)):
        n = sv[key]
        if n / rate > limit:
            errors.append("supervisor.%s: %d ticks at %g Hz is %.2f s, more than the %g s "
                          "this fault may take to act" % (key, n, rate, n / rate, limit))


def _check_gait_posture(d: Dict[str, Any], errors: List[str]) -> None:
    g = d["gait"]
    if g["type"] == "tripod" and g["duty_factor"] < 0.5:
        errors.append("gait.duty_factor: a tripod gait needs duty_factor >= 0.5 (three feet "
                      "down at all times), got %g" % g["duty_factor"])
    for key, levels in d["posture"]["levels"].items():
        if any(b < a for a, b in zip(levels, levels[1:])):
            errors.append("posture.levels.%s: expected non-decreasing levels "
                          "(up < up-up < ...), got %s" % (key, levels))


def state_dir() -> str:
    """Where machine-written files go for the packaged config: ``$HEXAPOD_STATE_DIR``,
    else ``$XDG_STATE_HOME/hexapod`` (``~/.local/state/hexapod``)."""
    return os.environ.get("HEXAPOD_STATE_DIR") or os.path.join(
        os.environ.get("XDG_STATE_HOME") or os.path.join(os.path.expanduser("~"), ".local",
                                                         "state"), "hexapod")


def _calibration_path(cal: str, base: str) -> str:
    """``calibration_file`` relative to the config's folder -- except for the packaged
    config, which lives in site-packages: an installed package never writes into
    itself, its calibration goes to ``state_dir()``."""
    if os.path.isabs(cal):
        return cal
    if os.path.abspath(base) == os.path.dirname(default_config_path()):
        return os.path.join(state_dir(), cal)
    return os.path.join(base, cal)


def _cross_checks(d: Dict[str, Any], errors: List[str]) -> None:
    """Rules a per-field schema cannot express."""
    _check_geometry(d, errors)
    _check_servos(d, errors)
    _check_loop(d, errors)
    _check_supervisor(d, errors)
    _check_gait_posture(d, errors)
    _check_foot_sensors(d.get("foot_sensors"), errors)
    _check_ground_model(d, errors)
    _check_hold(d, errors)


def _check_hold(d: Dict[str, Any], errors: List[str]) -> None:
    """The touch-down hold check trips on ``hold_open_s`` of open contact within the
    first ``hold_check_s`` of a stance: a longer ``hold_open_s`` could never trip (the
    check would be off without saying so; ``hold_check_s: 0`` is how to turn it off)."""
    td = d.get("touchdown") or {}
    check, open_s = td.get("hold_check_s"), td.get("hold_open_s")
    if isinstance(check, (int, float)) and isinstance(open_s, (int, float)) \
            and check > 0 and open_s > check:
        errors.append("touchdown.hold_open_s: %g s of open contact can never be reached "
                      "within hold_check_s (%g s); set it at most hold_check_s, or turn the "
                      "check off with hold_check_s: 0" % (open_s, check))


def _check_ground_model(d: Dict[str, Any], errors: List[str]) -> None:
    """The ground model learns from touch-downs: it needs foot contact sensing."""
    gm, td = d.get("ground_model") or {}, d.get("touchdown") or {}
    if gm.get("enabled") and not td.get("enabled"):
        errors.append("ground_model.enabled: the ground model learns from touch-downs and "
                      "needs touchdown.enabled (foot contact sensors); without them every "
                      "foot lands on the gait's plane")


def _check_foot_sensors(fs: Any, errors: List[str]) -> None:
    """Wiring rules of ``foot_sensors`` a per-field schema cannot express."""
    if not fs or fs.get("kind") in (None, "none"):
        return
    feet = [{"chip": c, "channel": ch, "nc_channel": nc}
            for c, ch, nc in _foot_wiring(fs["feet"], fs)]
    _check_foot_wiring(fs, feet, errors)
    if fs["kind"] == "fsr":
        _check_fsr(fs, feet, errors)


def _check_foot_wiring(fs: Dict[str, Any], feet: List[Dict[str, Any]],
                       errors: List[str]) -> None:
    """Every foot on a chip and channel that exist, no channel used twice."""
    fsr, kind = fs["fsr"], fs["kind"]
    used: Dict[Tuple[int, int], str] = {}
    for i, f in enumerate(feet):
        where = "foot_sensors.feet[%d]" % i
        pins = [f["channel"]] + ([f["nc_channel"]] if f.get("nc_channel") is not None else [])
        if kind == "fsr":
            if f["chip"] >= len(fsr["addresses"]):
                errors.append("%s.chip: ADC %d does not exist (foot_sensors.fsr.addresses has %d)"
                              % (where, f["chip"], len(fsr["addresses"])))
            if f["channel"] > 3:
                errors.append("%s.channel: an ADS1x15 has inputs 0-3, got %d"
                              % (where, f["channel"]))
            if f.get("nc_channel") is not None:
                errors.append("%s.nc_channel: only foot switches have a normally-closed pin"
                              % where)
        elif f["chip"] != 0:
            errors.append("%s.chip: foot switches are on one expander (chip 0), got %d"
                          % (where, f["chip"]))
        for p in pins:
            key = (f["chip"], p)
            if key in used:
                errors.append("%s: chip %d channel %d is used twice (also by %s)"
                              % (where, f["chip"], p, used[key]))
            else:
                used[key] = where


def _check_fsr(fs: Dict[str, Any], feet: List[Dict[str, Any]], errors: List[str]) -> None:
    """The ADCs, the divider's voltages and the sampling rate against ``stale_s``."""
    fsr = fs["fsr"]
    addrs = fsr["addresses"]
    if len(set(addrs)) != len(addrs):
        errors.append("foot_sensors.fsr.addresses: an address is listed twice: %s"
                      % ["0x%02X" % a for a in addrs])
    if 4 * len(addrs) < LEG_COUNT:
        errors.append("foot_sensors.fsr.addresses: six FSRs need two 4-channel ADCs, got %d"
                      % len(addrs))
    rates = ADS1115_RATES if fsr["chip"] == "ads1115" else ADS1015_RATES
    if fsr["data_rate_sps"] not in rates:
        errors.append("foot_sensors.fsr.data_rate_sps: the %s runs at %s SPS, got %d"
                      % (fsr["chip"].upper(), ", ".join(str(r) for r in rates),
                         fsr["data_rate_sps"]))
    if not any(abs(fsr["full_scale_v"] - v) < 1e-9 for v in ADS_FULL_SCALES):
        errors.append("foot_sensors.fsr.full_scale_v: the PGA ranges are %s V, got %g"
                      % (", ".join("%g" % v for v in ADS_FULL_SCALES), fsr["full_scale_v"]))
    if not fsr["open_v"] < fsr["short_v"] < min(fsr["supply_v"], fsr["full_scale_v"]):
        errors.append("foot_sensors.fsr: expected open_v < short_v < min(supply_v, "
                      "full_scale_v), got %g, %g, %g, %g" % (fsr["open_v"], fsr["short_v"],
                                                             fsr["supply_v"],
                                                             fsr["full_scale_v"]))
    base = fsr["supply_v"] * fsr["divider_ohm"] / (fsr["divider_ohm"] + fsr["bleed_ohm"])
    if base <= fsr["open_v"]:
        errors.append("foot_sensors.fsr: an unloaded foot reads %.3f V (bleed_ohm), not above "
                      "open_v %.3f V: a disconnected sensor could not be told from an "
                      "unloaded one" % (base, fsr["open_v"]))
    per_chip: Dict[int, int] = {}
    for f in feet:
        per_chip[f["chip"]] = per_chip.get(f["chip"], 0) + 1
    rounds = max(per_chip.values()) if per_chip else 1
    refresh = max(rounds * 1.5 / fsr["data_rate_sps"], 1.0 / fsr["sample_hz"])
    if fsr["sampler"] == "background" and 2 * refresh >= fs["stale_s"]:
        errors.append("foot_sensors.stale_s: %g s is less than two sampling rounds (~%.3f s "
                      "each: %d conversions per ADC at %d SPS, sample_hz %g); raise it, "
                      "the data rate or sample_hz" % (fs["stale_s"], refresh, rounds,
                                                      fsr["data_rate_sps"], fsr["sample_hz"]))


def _build(d: Dict[str, Any], source: str) -> RobotConfig:
    base = os.path.dirname(os.path.abspath(source)) if not source.startswith("<") else os.getcwd()
    cal = d["calibration_file"]
    sections: Dict[str, Any] = {}
    for key, cls in SECTIONS.items():
        sections[key] = _build_section(cls, d[key])
    for key, cls in OPTIONAL_SECTIONS.items():
        sub = d.get(key)
        if sub is None:
            sub = _section_spec(cls).check({}, key, [])
        sections[key] = _build_section(cls, sub)
    hw = d["hardware"]
    return RobotConfig(
        name=d["name"], source=source,
        joint_limits=_ro([[v * DEG for v in d["joint_limits_deg"][j]] for j in JOINTS]),
        standing_pose=_ro([v * DEG for v in d["standing_pose_deg"]]),
        calibration_path=_calibration_path(cal, base),
        board=_build_section(BoardConfig, hw["board"]),
        imu_hardware=_build_section(ImuHardwareConfig, hw["imu"]),
        **sections)


def parse_robot_config(data: Any, source: str = "<dict>") -> RobotConfig:
    """Validate an already-parsed YAML document and build the config objects."""
    errors: List[str] = []
    clean = validate(SCHEMA, data, errors)
    if clean is not None:
        _cross_checks(clean, errors)
    if errors:
        raise ConfigError(source, errors)
    cfg = _build(clean, source)
    # Reachability of the standing pose is checked by kinematics (it needs FK).
    from .kinematics import check_standing_pose
    problem = check_standing_pose(cfg)
    if problem:
        raise ConfigError(source, [problem])
    return cfg


def load_robot_config(path: Optional[str] = None) -> RobotConfig:
    """Read and validate a robot config file (default: the packaged muto.yaml)."""
    path = path or os.environ.get("HEXAPOD_CONFIG") or default_config_path()
    try:
        with open(path, "r", encoding="utf-8") as fh:
            text = fh.read()
    except OSError as exc:
        raise ConfigError(path, ["cannot read file: %s" % exc.strerror]) from None
    try:
        data = safeyaml.load(text, path)
    except yaml.YAMLError as exc:
        raise ConfigError(path, ["not valid YAML%s" % safeyaml.problem_text(exc)]) from None
    return parse_robot_config(data, source=path)


def load_yaml_dict(path: Optional[str] = None) -> Dict[str, Any]:
    """The raw YAML mapping of a config file (for tests and tools that derive variants)."""
    path = path or default_config_path()
    with open(path, "r", encoding="utf-8") as fh:
        return safeyaml.load(fh.read(), path)
