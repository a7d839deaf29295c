"""Offscreen rendering (``MUJOCO_GL=egl`` on a machine without a display).

``render_png(sim, path)`` writes one frame; ``VideoWriter(sim, path, fps)``
appends a frame whenever ``maybe_capture()`` is called at or after the next
frame time (imageio + ffmpeg for .mp4, or .gif). The camera follows the body.
"""
import os
from typing import Any, Dict, Optional

import numpy as np

_RENDERERS: Dict[int, Any] = {}


def _renderer(sim, width: int, height: int):
    os.environ.setdefault("MUJOCO_GL", "egl")
    import mujoco
    key = (id(sim), width, height)
    r = _RENDERERS.get(key)
    if r is None:
        r = mujoco.Renderer(sim.model, height=height, width=width)
        _RENDERERS[key] = r
    return r


def close_renderers(sim) -> None:
    for key in [k for k in _RENDERERS if k[0] == id(sim)]:
        try:
            _RENDERERS.pop(key).close()
        except Exception:  # noqa: BLE001 - best effort cleanup
            pass


def camera(sim, distance: float = 0.9, azimuth: float = 225.0, elevation: float = -22.0,
           lookat: Optional[np.ndarray] = None):
    """A free camera looking at the body (azimuth 225: from behind-left of the robot)."""
    import mujoco
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    p = sim.truth.body_position() if lookat is None else np.asarray(lookat, float)
    cam.lookat[:] = p
    cam.distance = distance
    cam.azimuth = azimuth
    cam.elevation = elevation
    return cam


def render_frame(sim, width: int = 960, height: int = 640, **cam: Any) -> np.ndarray:
    """(height, width, 3) uint8 RGB image of the current state."""
    r = _renderer(sim, width, height)
    r.update_scene(sim.data, camera=camera(sim, **cam))
    return r.render().copy()


def render_png(sim, path: str, width: int = 960, height: int = 640, **cam: Any) -> str:
    import imageio.v2 as imageio
    img = render_frame(sim, width, height, **cam)
    d = os.path.dirname(os.path.abspath(path))
    os.makedirs(d, exist_ok=True)
    imageio.imwrite(path, img)
    return path


class VideoWriter:
    """Frames at ``fps`` of simulated time; call ``maybe_capture()`` every control tick."""

    def __init__(self, sim, path: str, fps: int = 30, width: int = 960, height: int = 640,
                 **cam: Any):
        import imageio.v2 as imageio
        if fps <= 0:
            raise ValueError("fps must be > 0, got %r" % (fps,))
        self.sim, self.path, self.fps = sim, path, fps
        self.width, self.height, self.cam = width, height, cam
        d = os.path.dirname(os.path.abspath(path))
        os.makedirs(d, exist_ok=True)
        kw = {"fps": fps}
        if path.lower().endswith(".mp4"):
            kw.update(codec="libx264", quality=7, macro_block_size=8)
        elif path.lower().endswith(".gif"):
            kw = {"duration": 1.0 / fps}
        self._w = imageio.get_writer(path, **kw)
        self._next = sim.time
        self.frames = 0

    def maybe_capture(self) -> bool:
        if self.sim.time + 1e-9 < self._next:
            return False
        self._w.append_data(render_frame(self.sim, self.width, self.height, **self.cam))
        self.frames += 1
        self._next += 1.0 / self.fps
        return True

    def close(self) -> None:
        if self._w is not None:
            self._w.close()
            self._w = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
