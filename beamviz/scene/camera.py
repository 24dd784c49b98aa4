"""The camera shared by the CPU reference and the GPU: pixel rays and matrices.

A thin lens (lens_radius > 0) takes one lens sample per pass (`with_lens_sample`): that
pass's camera has its origin moved to the lens point, and every pixel ray aims at the point
its pinhole ray meets on the focus plane (at focus_distance along the view axis), so
defocus converges as passes accumulate, like the pixel jitter.

Conventions: image row 0 is the top of the picture; pixel (row i, column j) has its centre at
(j + 0.5, i + 0.5) in pixel units, offset by the pass's sub-pixel jitter (same for every
pixel of a pass, so the GPU can reproduce it with one projection). Camera space looks down -z
(OpenGL), with +x right and +y up.

The view and projection matrices are pyrr's (`create_look_at`, and the off-centre frustum of
`create_perspective_projection_from_bounds`, which is what a jittered or lens-sheared pass
needs); pyrr writes them for row vectors, this module hands them out for column vectors.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
import pyrr

from beamviz.scene import model as m


@dataclass(frozen=True)
class PinholeCamera:
    """A prepared pinhole camera.

    position : (3,) eye in world space, metres.
    forward, right, up : (3,) orthonormal world-space basis (forward = view direction).
    tan_half_fov : tan of half the vertical field of view.
    width, height : image size in pixels.
    lens_radius : thin-lens aperture radius, m (0: pinhole).
    focus_distance : distance of the focus plane along the view axis, m.
    lens_offset : (3,) this pass's lens point minus the lens centre (already added to
        `position`, which is where the pass's rays start).
    """

    position: np.ndarray
    forward: np.ndarray
    right: np.ndarray
    up: np.ndarray
    tan_half_fov: float
    width: int
    height: int
    lens_radius: float = 0.0
    focus_distance: float = 1.0
    lens_offset: np.ndarray = field(default_factory=lambda: np.zeros(3))

    @staticmethod
    def from_scene(camera: m.Camera, film: m.Film) -> PinholeCamera:
        eye = np.asarray(camera.position, float)
        view = np.asarray(camera.look_at, float) - eye
        look_distance = float(np.linalg.norm(view))
        right, up, back = view_basis(view, np.asarray(camera.up, float))
        forward = -back
        focus = camera.focus_distance if camera.focus_distance is not None else look_distance
        return PinholeCamera(eye, forward, right, up, float(np.tan(np.radians(camera.fov) / 2)),
                             film.width, film.height, camera.lens_radius, float(focus))

    def with_lens_sample(self, u: float, v: float) -> PinholeCamera:
        """The camera of a pass whose lens sample is (u, v) in [0, 1)²: a point of the lens
        disk, uniform in area (concentric-free polar map: r = R√u, φ = 2πv)."""
        r = self.lens_radius * np.sqrt(u)
        phi = 2.0 * np.pi * v
        offset = r * (np.cos(phi) * self.right + np.sin(phi) * self.up)
        return replace(self, position=self.position - self.lens_offset + offset,
                       lens_offset=offset)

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
        edge, y in pixels from the top edge. With a lens, the rays leave the lens point and
        meet the pinhole rays on the focus plane."""
        sx = (2.0 * x / self.width - 1.0) * self.tan_half_fov * self.aspect
        sy = (1.0 - 2.0 * y / self.height) * self.tan_half_fov
        d = (self.forward[None, :] + sx[:, None] * self.right[None, :]
             + sy[:, None] * self.up[None, :])
        if self.lens_radius > 0:
            d = self.focus_distance * d - self.lens_offset  # focus point, from the lens point
        return d / np.linalg.norm(d, axis=1, keepdims=True)

    def _look_from(self, eye: np.ndarray) -> np.ndarray:
        """The view matrix of this camera's basis with its eye at `eye` (column vectors)."""
        return _column_vectors(pyrr.matrix44.create_look_at(eye, eye + self.forward, self.up,
                                                            dtype=np.float64))

    def world_to_view(self) -> np.ndarray:
        """4×4 float64 matrix (column-vector convention) mapping world points to camera space
        (-z forward). Translation is included; the GPU uses camera-relative positions and
        the rotation alone instead (see `world_to_clip_camera_relative`)."""
        return self._look_from(self.position)

    def projection(self, near: float, far: float,
                   jitter: tuple[float, float] = (0.0, 0.0)) -> np.ndarray:
        """OpenGL perspective matrix (column-vector convention) whose pixel centres match
        `pixel_directions(jitter)` exactly: the jitter shifts the frustum by (dx, dy) pixels."""
        t = self.tan_half_fov
        # The near-plane window of the pinhole frustum is ±(half_w, half_h). The fragment at
        # window pixel centre c must see the ray through c + jitter, so the window moves by
        # (dx, -dy) pixels, 2·half_w/W and 2·half_h/H metres each (rows run down): an
        # off-centre frustum. A lens point offset by (lx, ly) from the lens centre moves it
        # by -(lx, ly)·near/f more, so the focus plane (at f) keeps its image.
        half_w, half_h = near * t * self.aspect, near * t
        lx, ly = self.lens_offset @ self.right, self.lens_offset @ self.up
        cx = 2.0 * jitter[0] / self.width * half_w - lx * near / self.focus_distance
        cy = -2.0 * jitter[1] / self.height * half_h - ly * near / self.focus_distance
        return _column_vectors(pyrr.matrix44.create_perspective_projection_from_bounds(
            cx - half_w, cx + half_w, cy - half_h, cy + half_h, near, far, dtype=np.float64))

    def world_to_clip_camera_relative(self, near: float, far: float,
                                      jitter: tuple[float, float] = (0.0, 0.0)) -> np.ndarray:
        """Projection × rotation for positions given relative to the eye (x - eye), so that
        float32 GPU coordinates stay precise far from the origin (docs/theory.md §6)."""
        return self.projection(near, far, jitter) @ self._look_from(np.zeros(3))


def view_basis(forward: np.ndarray, up_hint: np.ndarray) -> np.ndarray:
    """Rotation (3, 3) whose rows are right, up, back (= -forward, normalised): world ->
    view axes. An up hint parallel to `forward` falls back to the x axis, then the z axis
    (a light's map may point anywhere; a scene camera's up is checked by the loader)."""
    forward = forward / np.linalg.norm(forward)
    right = np.cross(forward, up_hint)
    if np.linalg.norm(right) < 1e-6:
        right = np.cross(forward, np.array([1.0, 0.0, 0.0]))
        if np.linalg.norm(right) < 1e-6:
            right = np.cross(forward, np.array([0.0, 0.0, 1.0]))
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    return np.stack([right, up, -forward])


def _column_vectors(matrix: np.ndarray) -> np.ndarray:
    """A pyrr matrix, which maps row vectors (v @ M), for column vectors (M @ v): its
    transpose. (gpu/targets.py's `mat4_bytes` transposes back for OpenGL's column-major
    upload.)"""
    return np.ascontiguousarray(matrix.T)
