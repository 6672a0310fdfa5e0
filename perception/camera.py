"""The pinhole camera model and THE one conversion between pybullet's OpenGL conventions and OpenCV's.

pybullet renders with an OpenGL view matrix (camera looks down its -z, y up), an OpenGL projection
matrix and a non-linear depth buffer in [0, 1]. Everything else in this project speaks OpenCV: an
optical frame with z forward, x right, y down, a 3x3 camera matrix with pixel centres at integer
coordinates, metric depth along z. This module is the only place that translates between the two.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from perception.errors import PerceptionInputError

# The OpenGL camera frame seen from the OpenCV optical frame: x kept, y and z flipped.
_CV_FROM_GL = np.diag([1.0, -1.0, -1.0, 1.0])


@dataclass(frozen=True)
class CameraModel:
    """Intrinsics of a square-pixel pinhole camera with a vertical field of view, as pybullet uses."""

    width_px: int
    height_px: int
    fov_deg: float
    """Vertical field of view."""
    near_m: float
    far_m: float

    def __post_init__(self) -> None:
        checks = (
            ("width_px", isinstance(self.width_px, int) and self.width_px > 0, "must be a whole number > 0"),
            ("height_px", isinstance(self.height_px, int) and self.height_px > 0, "must be a whole number > 0"),
            ("fov_deg", _finite(self.fov_deg) and 0.0 < self.fov_deg < 180.0, "must be in (0, 180) degrees"),
            ("near_m", _finite(self.near_m) and self.near_m > 0.0, "must be > 0"),
            ("far_m", _finite(self.far_m) and self.far_m > self.near_m, "must be > near_m"),
        )
        for name, ok, problem in checks:
            if not ok:
                raise PerceptionInputError("camera", name, f"{problem} (got {getattr(self, name)!r})")

    @classmethod
    def from_config(cls, config: object, source: str = "camera") -> CameraModel:
        """Build from any record with width_px, height_px, fov_deg, near_m, far_m (a scenario section)."""
        try:
            return cls(
                width_px=int(config.width_px),  # type: ignore[attr-defined]
                height_px=int(config.height_px),  # type: ignore[attr-defined]
                fov_deg=float(config.fov_deg),  # type: ignore[attr-defined]
                near_m=float(config.near_m),  # type: ignore[attr-defined]
                far_m=float(config.far_m),  # type: ignore[attr-defined]
            )
        except AttributeError as exc:
            raise PerceptionInputError(source, exc.name, "missing camera field") from None

    # --- intrinsics ------------------------------------------------------------------------------

    @property
    def focal_px(self) -> float:
        """Focal length in pixels (the same along x and y)."""
        return 0.5 * self.height_px / math.tan(math.radians(self.fov_deg) / 2.0)

    @property
    def intrinsic_cv(self) -> np.ndarray:
        """OpenCV camera matrix; the image centre lies between the two middle pixels."""
        f = self.focal_px
        return np.array(
            [[f, 0.0, 0.5 * self.width_px - 0.5], [0.0, f, 0.5 * self.height_px - 0.5], [0.0, 0.0, 1.0]]
        )

    def intrinsic_cv_offset(self, dx_px: float, dy_px: float) -> np.ndarray:
        """The camera matrix of a renderer whose image is shifted by (dx, dy) pixels from the ideal one."""
        k = self.intrinsic_cv
        k[0, 2] += dx_px
        k[1, 2] += dy_px
        return k

    # --- OpenGL matrices for pybullet -------------------------------------------------------------

    @property
    def projection_gl(self) -> list[float]:
        """The OpenGL projection matrix, column-major as ``getCameraImage`` wants it."""
        f = 1.0 / math.tan(math.radians(self.fov_deg) / 2.0)
        aspect = self.width_px / self.height_px
        n, far = self.near_m, self.far_m
        m = np.array(
            [
                [f / aspect, 0.0, 0.0, 0.0],
                [0.0, f, 0.0, 0.0],
                [0.0, 0.0, (far + n) / (n - far), 2.0 * far * n / (n - far)],
                [0.0, 0.0, -1.0, 0.0],
            ]
        )
        return m.flatten(order="F").tolist()

    @staticmethod
    def view_gl(world_from_camera: np.ndarray) -> list[float]:
        """The OpenGL view matrix (world -> GL camera), column-major, for an OpenCV optical-frame pose."""
        world_from_gl = np.asarray(world_from_camera, dtype=float) @ _CV_FROM_GL
        gl_from_world = invert_pose(world_from_gl)
        return gl_from_world.flatten(order="F").tolist()

    # --- depth buffer and back-projection ---------------------------------------------------------

    def metric_depth(self, depth_buffer: np.ndarray) -> np.ndarray:
        """pybullet's depth buffer (0..1, non-linear) -> metres along the optical axis; inf at the far plane."""
        # float32 throughout (12x faster than float64 on a 640x480 frame): the buffer itself is float32,
        # and the arithmetic adds about a micrometre at 1 m.
        d = np.asarray(depth_buffer, dtype=np.float32)
        n, f = np.float32(self.near_m), np.float32(self.far_m)
        z = (f * n) / (f - (f - n) * d)
        z[z >= f * np.float32(1.0 - 1e-5)] = np.inf  # the far plane (the buffer may hold 0.9999999 there)
        return z

    def rays_cv(self) -> np.ndarray:
        """(H, W, 2) normalised image coordinates ((u - cx) / f, (v - cy) / f) of every pixel centre."""
        k = self.intrinsic_cv
        u = (np.arange(self.width_px) - k[0, 2]) / k[0, 0]
        v = (np.arange(self.height_px) - k[1, 2]) / k[1, 1]
        uu, vv = np.meshgrid(u, v)
        return np.stack([uu, vv], axis=-1)


def back_project(depth_m: np.ndarray, intrinsic_cv: np.ndarray, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """Camera-frame 3-D points (N, 3) of the given pixels from metric depth."""
    z = depth_m[rows, cols].astype(np.float64)
    x = (cols - intrinsic_cv[0, 2]) / intrinsic_cv[0, 0] * z
    y = (rows - intrinsic_cv[1, 2]) / intrinsic_cv[1, 1] * z
    return np.stack([x, y, z], axis=-1)


def project(points_camera: np.ndarray, intrinsic_cv: np.ndarray) -> np.ndarray:
    """(N, 2) pixel coordinates (u, v) of camera-frame points (z > 0)."""
    p = np.atleast_2d(points_camera)
    u = intrinsic_cv[0, 0] * p[:, 0] / p[:, 2] + intrinsic_cv[0, 2]
    v = intrinsic_cv[1, 1] * p[:, 1] / p[:, 2] + intrinsic_cv[1, 2]
    return np.stack([u, v], axis=-1)


def transform(pose: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Apply a 4x4 pose to (N, 3) points."""
    return points @ pose[:3, :3].T + pose[:3, 3]


def invert_pose(pose: np.ndarray) -> np.ndarray:
    """Inverse of a rigid 4x4 transform."""
    out = np.eye(4)
    r = pose[:3, :3]
    out[:3, :3] = r.T
    out[:3, 3] = -r.T @ pose[:3, 3]
    return out


def look_at(eye_m: np.ndarray, target_m: np.ndarray, up_world: np.ndarray | None = None) -> np.ndarray:
    """The world_from_camera pose (OpenCV optical frame) of a camera at ``eye_m`` looking at ``target_m``."""
    eye = np.asarray(eye_m, dtype=float)
    z = np.asarray(target_m, dtype=float) - eye
    norm = np.linalg.norm(z)
    if not np.isfinite(norm) or norm < 1e-9:
        raise ValueError("camera eye and target coincide")
    z /= norm
    up = np.array([0.0, 0.0, 1.0]) if up_world is None else np.asarray(up_world, dtype=float)
    if abs(float(np.dot(up, z))) > 0.999:  # looking straight up or down: pick another up
        up = np.array([1.0, 0.0, 0.0])
    x = np.cross(z, up)  # OpenCV x points right when y points down (= -up)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    pose = np.eye(4)
    pose[:3, 0], pose[:3, 1], pose[:3, 2], pose[:3, 3] = x, y, z, eye
    return pose


def _finite(value: object) -> bool:
    return isinstance(value, int | float) and math.isfinite(float(value))
