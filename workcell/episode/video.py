"""An MP4 of the arm at work, recorded from a fixed overview camera as a simulation hook."""

from __future__ import annotations

import logging
import os
import tempfile
from pathlib import Path

import imageio_ffmpeg
import numpy as np
import pybullet as p

from workcell.core.sim import Simulation

log = logging.getLogger(__name__)


class VideoRecorder:
    """Renders the scene every ``1 / fps`` simulated seconds and streams the frames into an MP4.

    The file is written to a temporary name and renamed on :meth:`close`, so an interrupted run leaves
    no half-written video behind.
    """

    def __init__(self, sim: Simulation, path: str | os.PathLike, *, eye_m, target_m,
                 width_px: int = 640, height_px: int = 480, fps: float = 15.0, fov_deg: float = 60.0,
                 renderer: int = p.ER_TINY_RENDERER, follow=None, follow_gain: float = 0.08) -> None:
        """``follow``: an optional callable giving a world point (e.g. the TCP) that the camera pans to,
        smoothly (``follow_gain`` per frame), keeping the eye's offset from the target."""
        self.sim = sim
        self.path = Path(path)
        self.width_px, self.height_px, self.fps = width_px, height_px, fps
        self._eye = np.asarray(eye_m, dtype=float)
        self._target = np.asarray(target_m, dtype=float)
        self._follow = follow
        self._gain = follow_gain
        self._view = p.computeViewMatrix(eye_m, target_m, (0, 0, 1), physicsClientId=sim.client)
        self._proj = p.computeProjectionMatrixFOV(fov_deg, width_px / height_px, 0.05, 20.0,
                                                  physicsClientId=sim.client)
        self._renderer = renderer
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{self.path.stem}.", suffix=".mp4", dir=self.path.parent)
        os.close(fd)
        self._tmp = Path(tmp)
        self._writer = imageio_ffmpeg.write_frames(
            str(self._tmp), (width_px, height_px), fps=fps, codec="libx264", pix_fmt_out="yuv420p",
            macro_block_size=8, ffmpeg_log_level="error", quality=6,
        )
        self._writer.send(None)
        self._next_frame_s = 0.0
        self.frames = 0
        sim.add_hook(self)

    def frame(self) -> np.ndarray:
        if self._follow is not None:
            offset = self._eye - self._target
            self._target = self._target + self._gain * (np.asarray(self._follow(), dtype=float) - self._target)
            self._eye = self._target + offset
            self._view = p.computeViewMatrix(self._eye.tolist(), self._target.tolist(), (0, 0, 1),
                                             physicsClientId=self.sim.client)
        _, _, rgba, _, _ = p.getCameraImage(self.width_px, self.height_px, self._view, self._proj,
                                            renderer=self._renderer, physicsClientId=self.sim.client)
        return np.asarray(rgba, dtype=np.uint8).reshape(self.height_px, self.width_px, 4)[:, :, :3]

    def __call__(self, sim: Simulation) -> None:
        if sim.sim_time_s + 1e-9 < self._next_frame_s:
            return
        self._next_frame_s += 1.0 / self.fps
        self._writer.send(np.ascontiguousarray(self.frame()))
        self.frames += 1

    def close(self) -> Path:
        self.sim.remove_hook(self)
        if self.frames == 0:
            self._writer.send(np.ascontiguousarray(self.frame()))
            self.frames = 1
        self._writer.close()
        os.chmod(self._tmp, 0o644)
        os.replace(self._tmp, self.path)
        return self.path

    def abort(self) -> None:
        self.sim.remove_hook(self)
        try:
            self._writer.close()
        finally:
            self._tmp.unlink(missing_ok=True)
