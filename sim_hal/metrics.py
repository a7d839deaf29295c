"""Run summaries from a log of ground-truth samples (``Truth.sample()`` dicts).

``TruthLog`` collects samples; ``summarize(log, terrain)`` reduces them to a
JSON-ready dict (what ``hexapod sim --json`` prints). Pure numpy: no MuJoCo.
"""
import math
from typing import Any, Dict, List, Optional

import numpy as np


class TruthLog:
    """Append ``sim.truth.sample()`` dicts; ``every`` keeps one sample in N calls."""

    def __init__(self, every: int = 1):
        self.every = max(1, int(every))
        self.samples: List[Dict[str, Any]] = []
        self._n = 0

    def record(self, sim, force: bool = False) -> None:
        if force or self._n % self.every == 0:
            self.samples.append(sim.truth.sample())
        self._n += 1

    def __len__(self) -> int:
        return len(self.samples)

    def array(self, key: str) -> np.ndarray:
        return np.array([s[key] for s in self.samples])


def summarize(log: Any, terrain: Optional[Any] = None) -> Dict[str, Any]:
    """Fell?, displacement, creep, roll / pitch extremes, goal crossing, power."""
    samples = log.samples if isinstance(log, TruthLog) else list(log)
    if not samples:
        raise ValueError("summarize: the log has no samples")
    t = np.array([s["t"] for s in samples])
    pos = np.array([s["pos"] for s in samples])
    ang = np.degrees(np.array([s["angles"] for s in samples]))
    feet = np.array([s["feet"] for s in samples])
    contacts = np.array([s["contacts"] for s in samples])
    fallen = np.array([s["fallen"] for s in samples], bool)
    power = np.array([s["power"] for s in samples])
    disp = pos[-1] - pos[0]
    both = contacts[0] & contacts[-1]
    foot_disp = np.linalg.norm(feet[-1] - feet[0], axis=1)
    out: Dict[str, Any] = {
        "duration_s": round(float(t[-1] - t[0]), 6),
        "samples": len(samples),
        "fell": bool(fallen.any()),
        "fall_time_s": round(float(t[np.argmax(fallen)]), 4) if fallen.any() else None,
        "body_start_m": [round(float(v), 6) for v in pos[0]],
        "body_end_m": [round(float(v), 6) for v in pos[-1]],
        "body_displacement_mm": [round(float(v) * 1e3, 4) for v in disp],
        "forward_progress_m": round(float(disp[1]), 6),
        # creep: how far the body moved in total (meaningful for a standing run)
        "creep_mm": round(float(np.linalg.norm(disp)) * 1e3, 4),
        "foot_creep_mm": round(float(foot_disp[both].max()) * 1e3, 4) if both.any() else None,
        "pitch_deg": {"min": round(float(ang[:, 0].min()), 3), "max": round(float(ang[:, 0].max()), 3)},
        "roll_deg": {"min": round(float(ang[:, 1].min()), 3), "max": round(float(ang[:, 1].max()), 3)},
        "yaw_deg": {"min": round(float(ang[:, 2].min()), 3), "max": round(float(ang[:, 2].max()), 3)},
        "mean_power_w": round(float(power.mean()), 4),
        "feet_in_contact_mean": round(float(contacts.sum(axis=1).mean()), 3),
    }
    if terrain is not None:
        out["terrain"] = terrain.name
        out["goal_y_m"] = round(float(terrain.goal_y), 6)
        crossed = pos[:, 1] >= terrain.goal_y
        out["reached_goal"] = bool(crossed.any())
        out["goal_time_s"] = round(float(t[np.argmax(crossed)] - t[0]), 4) if crossed.any() else None
        a0 = math.degrees(terrain.slope_angle(terrain.start[1]))
        out["terrain_pitch_at_start_deg"] = round(a0, 4)
    return out
