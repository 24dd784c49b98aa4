"""The progressive deep shadow map of the camera rays through grid media (docs/theory.md §5.2,
option A): a low-resolution camera-space map of optical depth as a function of distance.

Each pass traces one ray per map texel through a randomly jittered point of the texel's
footprint and ray-marches the grids with a random phase, storing τ at S + 1 evenly spaced
distances up to a common far distance; the GPU reads τ by trilinear interpolation (linear in
τ, never in Tr) and adds it to the exact per-pixel optical depth of the homogeneous media.

Why it converges: the jitter makes each pass's map an unbiased sample of the footprint-
filtered τ, and the footprint shrinks with the passes like the beam radius (texel size ∝
r_i/r_1), so the filter bias vanishes as the radius bias does, down to one texel per pixel.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from beamviz.hetero.depth_table import map_samples, march_table
from beamviz.scene.camera import PinholeCamera
from beamviz.scene.prepare import MediaTable
from beamviz.shoot.tracking import grid_exit


@dataclass(frozen=True)
class ShadowMapPass:
    """One pass's map.

    tau : (S + 1, Hd, Wd) float32 optical depth, rows top-first, slice k at k·far/S.
    far : m; node_jitter : (jx, jy) offset of the sample rays in texels, in [-0.5, 0.5).
    """

    tau: np.ndarray
    far: float
    node_jitter: tuple[float, float]

    @property
    def size(self) -> tuple[int, int]:
        return self.tau.shape[2], self.tau.shape[1]


def map_resolution(camera: PinholeCamera, base: int, shrink: float) -> tuple[int, int]:
    """(Wd, Hd): `base` texels across the longer image side, grown by 1/shrink (the
    radius ratio r_i/r_1), never finer than the image."""
    longest = max(camera.width, camera.height)
    texels = base / max(shrink, 1e-9)
    wd = int(min(camera.width, max(1, np.ceil(texels * camera.width / longest))))
    hd = int(min(camera.height, max(1, np.ceil(texels * camera.height / longest))))
    return wd, hd


def build_map(media: MediaTable, camera: PinholeCamera, *, base: int, slices: int,
              shrink: float, rng: np.random.Generator) -> ShadowMapPass:
    wd, hd = map_resolution(camera, base, shrink)
    jx, jy = rng.random(2) - 0.5
    a, b = np.meshgrid(np.arange(wd), np.arange(hd))
    x = (a.ravel() + 0.5 + jx) * camera.width / wd
    y = (b.ravel() + 0.5 + jy) * camera.height / hd
    dirs = camera.directions_at(x, y)
    origins = np.broadcast_to(camera.position, dirs.shape)
    far = float(grid_exit(media, origins, dirs).max(initial=0.0))
    samples = map_samples(media, far, slices, shrink)
    table = march_table(media, origins, dirs, np.full(len(dirs), far), samples=samples,
                        offset=float(rng.random()), far=np.full(len(dirs), far))
    tau = table.tau.T.reshape(-1, hd, wd).astype(np.float32)
    return ShadowMapPass(tau, far, (float(jx), float(jy)))
