"""Light-space deep shadow maps: the grid medium's optical depth from each light, for the
GPU's surface lighting (the light leg of direct light through smoke).

Each light gets a (U, V, S + 1) map of τ along rays leaving it, at S + 1 evenly spaced
distances up to the last grid exit: a point light's rays by latitude-longitude about +z of
its frame, a spot light's by a perspective square over its cone, a directional light's as
parallel rays from a square over its aperture. Like the camera map (beamviz.hetero.dsm) each
pass jitters the rays inside their texels and the marching phase, and the texels shrink with
the radius down to `max_texels` across (the film's longer side: a map finer than the pixels
that read it adds memory and time per pass, not accuracy; the camera map stops at one texel
per pixel too), so memory and time stay flat as passes accumulate. The slices are already
bounded: their step never goes below the grid's half-voxel march step.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from beamviz.hetero.depth_table import march_table
from beamviz.scene.prepare import LIGHT_DIRECTIONAL, LIGHT_POINT, LightTable, MediaTable
from beamviz.shoot.phase import orthonormal_basis
from beamviz.shoot.tracking import grid_exit, march_step

MODE_POINT, MODE_SPOT, MODE_DIRECTIONAL = 0, 1, 2  # shared with passes/surface_grid.glsl


@dataclass(frozen=True)
class LightMap:
    """One light's map. tau : (S + 1, V, U) float32; axis, tangent, bitangent : its frame;
    scale : tan of the spot half-angle, or the aperture radius; far : m; jitter : texels."""

    mode: int
    tau: np.ndarray
    axis: np.ndarray
    tangent: np.ndarray
    bitangent: np.ndarray
    scale: float
    far: float
    jitter: tuple[float, float]


def light_frame(lights: LightTable, i: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    axis = np.array([0.0, 0.0, 1.0]) if lights.kind[i] == LIGHT_POINT else lights.direction[i]
    t, b = orthonormal_basis(axis[None])
    return axis, t[0], b[0]


def light_rays(lights: LightTable, i: int, u: np.ndarray, v: np.ndarray
               ) -> tuple[int, np.ndarray, np.ndarray, float]:
    """(mode, origins (N, 3), directions (N, 3), scale) of light i's map rays at map
    coordinates u, v in [0, 1]."""
    axis, t, b = light_frame(lights, i)
    if lights.kind[i] == LIGHT_DIRECTIONAL:
        radius = float(lights.aperture_radius[i])
        origins = (lights.position[i] + np.outer(radius * (2 * u - 1), t)
                   + np.outer(radius * (2 * v - 1), b))
        return MODE_DIRECTIONAL, origins, np.broadcast_to(axis, origins.shape), radius
    origins = np.broadcast_to(lights.position[i], (len(u), 3))
    if lights.kind[i] == LIGHT_POINT:
        phi = 2 * np.pi * (u - 0.5)
        cos = 2 * v - 1
        sin = np.sqrt(np.maximum(0.0, 1 - cos * cos))
        dirs = (np.outer(sin * np.cos(phi), t) + np.outer(sin * np.sin(phi), b)
                + np.outer(cos, axis))
        return MODE_POINT, origins, dirs, 1.0
    tan_max = float(np.tan(np.arccos(np.clip(lights.cos_max[i], -1.0, 1.0))))
    dirs = axis + np.outer(tan_max * (2 * u - 1), t) + np.outer(tan_max * (2 * v - 1), b)
    return MODE_SPOT, origins, dirs / np.linalg.norm(dirs, axis=1, keepdims=True), tan_max


def build_light_maps(media: MediaTable, lights: LightTable, *, base: int, slices: int,
                     shrink: float, rng: np.random.Generator,
                     max_texels: int | None = None) -> tuple[LightMap, ...]:
    texels = int(max(1, np.ceil(base / max(shrink, 1e-9))))
    if max_texels is not None:
        texels = max(min(texels, max_texels), 1)
    n_slices = int(max(1, np.ceil(slices / max(shrink, 1e-9))))
    maps = []
    for i in range(lights.count):
        jx, jy = rng.random(2) - 0.5
        a, b = np.meshgrid(np.arange(texels), np.arange(texels))
        u = (a.ravel() + 0.5 + jx) / texels
        v = (b.ravel() + 0.5 + jy) / texels
        mode, origins, dirs, scale = light_rays(lights, i, u, v)
        far = float(grid_exit(media, origins, dirs).max(initial=0.0))
        step = max(far / n_slices, march_step(media)) if far > 0 else 1.0
        table = march_table(media, np.ascontiguousarray(origins), np.ascontiguousarray(dirs),
                            np.full(len(u), far), step=step, offset=float(rng.random()),
                            far=np.full(len(u), far))
        tau = table.tau.T.reshape(-1, texels, texels).astype(np.float32)
        axis, t, bt = light_frame(lights, i)
        maps.append(LightMap(mode, tau, axis, t, bt, scale, far, (float(jx), float(jy))))
    return tuple(maps)
