"""MuJoCo simulation HAL: the Muto robot generated from ``RobotConfig`` and a roof library.

    from hexapod.sim_hal import SimHal, make_terrain, TERRAIN_NAMES
    sim = SimHal(cfg, terrain="pitch-4/12", seed=0, realism=True, initial="standing")
    sim.hal      # hexapod.hal.Hal for the controller (simulated clock)
    sim.truth    # ground truth for metrics and tests

Importing this package does not import mujoco; constructing a ``SimHal`` does.
"""
import os

# Offscreen rendering without a display: MuJoCo reads MUJOCO_GL when it is imported.
if "MUJOCO_GL" not in os.environ and not os.environ.get("DISPLAY"):
    os.environ["MUJOCO_GL"] = "egl"

from .hal import SimHal  # noqa: E402
from .params import SimParams  # noqa: E402
from .presets import PRESETS, apply_preset  # noqa: E402
from .terrain import TERRAIN_NAMES, Terrain, family_scene, make_terrain  # noqa: E402


__all__ = ["PRESETS", "apply_preset", "SimHal", "SimParams", "TERRAIN_NAMES", "Terrain",
           "family_scene", "make_terrain"]
