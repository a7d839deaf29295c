"""Named simulator presets: the ``sim:`` section of the robot config changed as a whole.

* ``default`` -- the config as it is (``config/muto.yaml`` ``sim:``, or its defaults).
* ``fast``    -- the default without the servos' lost motion (deadband and backlash: 18
  passive joints that cost ~2.5x in physics time); everything else kept. For long
  sweeps and interactive work; ``hexapod bench sim --sim-preset fast``.
* ``soft``    -- the default with MuJoCo's soft friction (no noslip post-solver): a loaded
  foot below the friction limit still creeps (~0.3 mm/s on 7/12 standing). The model of
  every result measured before the noslip default (docs/simulation.md).
* ``legacy``  -- the simulator as it was before issue #15: MuJoCo's stiffest usable
  contact (solref 0.005 1, solimp 0.95 0.99 0.001), no lost motion, armature 0.005, a
  stiff 7.8 V supply, the 7.3 ms wire time as the only bus latency, an error-free IMU at
  the CoG, link masses at the link midpoints, soft friction. For "was X with the old model".
"""
from typing import Any, Dict

PRESETS: Dict[str, Dict[str, Any]] = {
    "default": {},
    "fast": {"servo_deadband": 0.0, "servo_backlash": 0.0},
    "soft": {"contact_noslip_iterations": 0},
    "legacy": {
        "contact_timeconst": 0.005, "contact_dampratio": 1.0,
        "contact_solimp": (0.95, 0.99, 0.001),
        "servo_deadband": 0.0, "servo_backlash": 0.0, "servo_armature": 0.005,
        "servo_rated_voltage": 7.8, "battery_voltage": 7.8, "battery_resistance": 0.0,
        "bus_latency": 84 * 10 / 115200.0, "bus_jitter": 0.0,
        "imu_accel_bias": 0.0, "imu_accel_scale": 0.0, "imu_gyro_scale": 0.0,
        "imu_misalignment": 0.0, "imu_position": None,       # None: at the CoG offset
        "servo_masses_at_joints": False, "contact_noslip_iterations": 0,
    },
}


def apply_preset(cfg, name: str):
    """``cfg`` with the named preset's ``sim`` values (ValueError for an unknown name)."""
    if name not in PRESETS:
        raise ValueError("unknown sim preset %r (known: %s)" % (name, ", ".join(PRESETS)))
    changes = dict(PRESETS[name])
    if "imu_position" in changes and changes["imu_position"] is None:
        changes["imu_position"] = cfg.mass.cog_offset
    return cfg.with_sim(**changes) if changes else cfg
