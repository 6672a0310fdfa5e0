"""An MP4 of the arm at work, drawn in a process of its own from a copy of the scene.

Rendering the episode's own client costs 80-150 ms a frame whatever the resolution (the EGL plugin in
software, every fruit at 1,280 triangles), and would hold the simulation while it draws. The recorder
instead starts a render process holding a :class:`SceneCopy`: the same scene built again from the same
random state at :data:`~workcell.world.meshes.VIEW_DETAIL`, on a client without the plugin (pybullet's
TinyRenderer). On each of its frames the episode sends the copy the state of what moves (the robot's
joints, the fruit) and goes on; the copy is never stepped, and nothing flows back but the finished file.
"""

from __future__ import annotations

import logging
import multiprocessing
import os
import tempfile
from pathlib import Path

import imageio_ffmpeg
import numpy as np
import pybullet as p

from workcell.core.scenario import Scenario
from workcell.core.sim import Simulation
from workcell.world.replica import SceneCopy, fruit_ids, scene_state
from workcell.world.scene import Scene

log = logging.getLogger(__name__)

VIDEO_SIZE_PX = (256, 192)
"""Width and height of the recording. TinyRenderer's cost grows with the pixels: the render process draws
a frame of the orchard in 25-30 ms at this size on one core (35-40 ms at 320 x 240, 65 ms at 480 x 360)."""
VIDEO_FPS = 8.0
"""Frames per simulated second, played back at the same rate (real time): 8 frames cost the render
process about 0.2-0.25 s of each simulated second, less than the episode's own 0.24-0.30 s plus the encoder,
so the render process keeps pace on the second core and the episode does not wait for it."""
FOV_DEG = 60.0
CLOSE_TIMEOUT_S = 120.0
"""How long :meth:`VideoRecorder.close` waits for the render process to draw what is queued and finish."""

def _render_process(conn, scenario: Scenario, seed, rng_state: dict, fruit_ids, with_robot: bool, tmp_path: str,
                    size_px: tuple[int, int], fps: float) -> None:
    """The render process: build the copy, then draw and encode each state sent until None comes."""
    from workcell.core.native import native_output_discarded

    writer = None
    try:
        with native_output_discarded():
            copy = SceneCopy(scenario, seed, rng_state, fruit_ids, with_robot)
        projection = p.computeProjectionMatrixFOV(FOV_DEG, size_px[0] / size_px[1], 0.05, 20.0,
                                                  physicsClientId=copy.client)
        writer = imageio_ffmpeg.write_frames(tmp_path, size_px, fps=fps, codec="libx264", pix_fmt_out="yuv420p",
                                             macro_block_size=8, ffmpeg_log_level="error", quality=6)
        writer.send(None)
        frames = 0
        while (message := conn.recv()) is not None:
            state, view = message
            copy.apply(state)
            writer.send(np.ascontiguousarray(copy.render(view, projection, size_px)))
            frames += 1
        writer.close()
        writer = None
        copy.close()
        conn.send(("done", frames))
    except BaseException as exc:  # the parent reports it; the episode itself goes on
        if writer is not None:
            writer.close()
        try:
            conn.send(("error", f"{type(exc).__name__}: {exc}"))
        except OSError:
            pass
    finally:
        conn.close()


class VideoRecorder:
    """Sends the scene's state to the render process every ``1 / fps`` simulated seconds; an MP4 at close.

    The file is written to a temporary name and renamed on :meth:`close`, so an interrupted run leaves
    no half-written video behind.
    """

    def __init__(self, sim: Simulation, path: str | os.PathLike, scene: Scene, rng_state: dict, *, eye_m,
                 target_m, size_px: tuple[int, int] = VIDEO_SIZE_PX, fps: float = VIDEO_FPS, follow=None,
                 follow_gain: float = 0.15) -> None:
        """``follow``: an optional callable giving a world point (e.g. the TCP) that the camera pans to,
        smoothly (``follow_gain`` per frame), keeping the eye's offset from the target."""
        self.sim = sim
        self.scene = scene
        self.path = Path(path)
        self.width_px, self.height_px = size_px
        self.fps = fps
        self._eye = np.asarray(eye_m, dtype=float)
        self._target = np.asarray(target_m, dtype=float)
        self._follow = follow
        self._gain = follow_gain
        self._proj = p.computeProjectionMatrixFOV(FOV_DEG, self.width_px / self.height_px, 0.05, 20.0,
                                                  physicsClientId=sim.client)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{self.path.stem}.", suffix=".mp4", dir=self.path.parent)
        os.close(fd)
        self._tmp = Path(tmp)
        context = multiprocessing.get_context("spawn")  # no fork of a process holding pybullet clients
        self._conn, theirs = context.Pipe()
        self._process = context.Process(
            target=_render_process, name="workcell-video", daemon=True,
            args=(theirs, scene.scenario, scene.seed, rng_state, fruit_ids(scene),
                  scene.robot is not None, str(self._tmp), size_px, fps))
        self._process.start()
        theirs.close()
        self._next_frame_s = sim.sim_time_s
        self.frames = 0
        self._failed: str | None = None
        sim.add_hook(self)

    @property
    def target_m(self) -> np.ndarray:
        return self._target.copy()

    @property
    def eye_m(self) -> np.ndarray:
        return self._eye.copy()

    def view_matrix(self, eye_m=None) -> tuple[float, ...]:
        """pybullet's view matrix of the recorder's eye (or ``eye_m``) looking at its current target."""
        eye = self._eye if eye_m is None else np.asarray(eye_m, dtype=float)
        return p.computeViewMatrix(eye.tolist(), self._target.tolist(), (0, 0, 1), physicsClientId=self.sim.client)

    def projection_matrix(self) -> tuple[float, ...]:
        return self._proj

    def _send_frame(self) -> None:
        if self._follow is not None:
            offset = self._eye - self._target
            self._target = self._target + self._gain * (np.asarray(self._follow(), dtype=float) - self._target)
            self._eye = self._target + offset
        if self._failed is not None:
            return
        try:
            self._conn.send((scene_state(self.scene), self.view_matrix()))
            self.frames += 1
        except OSError as exc:  # the render process is gone; close() says why
            self._failed = f"the render process stopped ({exc})"

    def __call__(self, sim: Simulation) -> None:
        if sim.sim_time_s + 1e-9 < self._next_frame_s:
            return
        self._next_frame_s += 1.0 / self.fps
        self._send_frame()

    def close(self) -> Path:
        """Wait for the render process to draw what is queued; the MP4 under its name. RuntimeError if the
        render process failed (no file is left)."""
        self.sim.remove_hook(self)
        if self.frames == 0:
            self._send_frame()
        reply = None
        try:
            self._conn.send(None)
            if self._conn.poll(CLOSE_TIMEOUT_S):
                reply = self._conn.recv()
        except (OSError, EOFError) as exc:
            self._failed = self._failed or f"the render process stopped ({exc})"
        self._stop()
        if reply is None or reply[0] != "done":
            self._tmp.unlink(missing_ok=True)
            why = reply[1] if reply is not None else self._failed or "the render process did not finish"
            raise RuntimeError(f"{self.path}: no video: {why}")
        os.chmod(self._tmp, 0o644)
        os.replace(self._tmp, self.path)
        return self.path

    def abort(self) -> None:
        self.sim.remove_hook(self)
        self._stop(kill=True)
        self._tmp.unlink(missing_ok=True)

    def _stop(self, kill: bool = False) -> None:
        if kill and self._process.is_alive():
            self._process.terminate()
        self._process.join(timeout=10.0)
        if self._process.is_alive():
            self._process.kill()
            self._process.join()
        self._conn.close()
