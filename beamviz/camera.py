"""The pinhole camera shared by the CPU reference and the GPU: pixel rays and matrices.

Conventions: image row 0 is the top of the picture; pixel (row i, column j) has its centre at
(j + 0.5, i + 0.5) in pixel units, offset by the pass's sub-pixel jitter (same for every
pixel of a pass, so the GPU can reproduce it with one projection). Camera space looks down -z
(OpenGL), with +x right and +y up.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from beamviz.scene import model as m


@dataclass(frozen=True)
class PinholeCamera:
    """A prepared pinhole camera.

    position : (3,) eye in world space, metres.
    forward, right, up : (3,) orthonormal world-space basis (forward = view direction).
    tan_half_fov : tan of half the vertical field of view.
    width, height : image size in pixels.
    """

    position: np.ndarray
    forward: np.ndarray
    right: np.ndarray
    up: np.ndarray
    tan_half_fov: float
    width: int
    height: int

    @staticmethod
    def from_scene(camera: m.Camera, film: m.Film) -> PinholeCamera:
        eye = np.asarray(camera.position, float)
        forward = np.asarray(camera.look_at, float) - eye
        forward /= np.linalg.norm(forward)
        right = np.cross(forward, np.asarray(camera.up, float))
        right /= np.linalg.norm(right)
        up = np.cross(right, forward)
        return PinholeCamera(eye, forward, right, up, float(np.tan(np.radians(camera.fov) / 2)),
                             film.width, film.height)

    @property
    def aspect(self) -> float:
        return self.width / self.height

    def pixel_directions(self, jitter: tuple[float, float] = (0.0, 0.0)) -> np.ndarray:
        """Unit ray directions (H*W, 3) float64, row-major from the top-left pixel.

        `jitter` is the sub-pixel offset (dx, dy) in pixels, each in [-0.5, 0.5); dy > 0
        moves the sample down the image.
        """
        jj, ii = np.meshgrid(np.arange(self.width) + 0.5 + jitter[0],
                             np.arange(self.height) + 0.5 + jitter[1])
        return self.directions_at(jj.ravel(), ii.ravel())

    def directions_at(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Unit directions (N, 3) through continuous image points: x in pixels from the left
        edge, y in pixels from the top edge."""
        sx = (2.0 * x / self.width - 1.0) * self.tan_half_fov * self.aspect
        sy = (1.0 - 2.0 * y / self.height) * self.tan_half_fov
        d = (self.forward[None, :] + sx[:, None] * self.right[None, :]
             + sy[:, None] * self.up[None, :])
        return d / np.linalg.norm(d, axis=1, keepdims=True)

    def world_to_view(self) -> np.ndarray:
        """4×4 float64 matrix (column-vector convention) mapping world points to camera space
        (-z forward). Translation is included; the GPU uses `rotation_only=True` with
        camera-relative positions instead (see `world_to_clip`)."""
        r = np.stack([self.right, self.up, -self.forward])
        mat = np.eye(4)
        mat[:3, :3] = r
        mat[:3, 3] = -r @ self.position
        return mat

    def projection(self, near: float, far: float,
                   jitter: tuple[float, float] = (0.0, 0.0)) -> np.ndarray:
        """OpenGL perspective matrix (column-vector convention) whose pixel centres match
        `pixel_directions(jitter)` exactly: the jitter shifts the frustum by (dx, dy) pixels."""
        t = self.tan_half_fov
        proj = np.zeros((4, 4))
        proj[0, 0] = 1.0 / (t * self.aspect)
        proj[1, 1] = 1.0 / t
        # The fragment at window pixel centre c must see the ray through c + jitter, so NDC is
        # shifted by -2dx/W in x and +2dy/H in y (rows run down). NDC x = P00·x/(-z) - P02, so
        # the shift goes in the third column (a sheared frustum).
        proj[0, 2] = 2.0 * jitter[0] / self.width
        proj[1, 2] = -2.0 * jitter[1] / self.height
        proj[2, 2] = -(far + near) / (far - near)
        proj[2, 3] = -2.0 * far * near / (far - near)
        proj[3, 2] = -1.0
        return proj

    def world_to_clip_camera_relative(self, near: float, far: float,
                                      jitter: tuple[float, float] = (0.0, 0.0)) -> np.ndarray:
        """Projection × rotation for positions given relative to the eye (x - eye), so that
        float32 GPU coordinates stay precise far from the origin (theory.md §6)."""
        view = np.eye(4)
        view[:3, :3] = np.stack([self.right, self.up, -self.forward])
        return self.projection(near, far, jitter) @ view
