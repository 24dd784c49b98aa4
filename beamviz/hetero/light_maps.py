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

from beamviz.hetero.depth_table import map_samples, march_table
from beamviz.scene.prepare import LIGHT_DIRECTIONAL, LIGHT_POINT, LightTable, MediaTable
from beamviz.shoot.phase import orthonormal_basis
from beamviz.shoot.tracking import grid_exit

MODE_POINT, MODE_SPOT, MODE_DIRECTIONAL = 0, 1, 2  # shared with passes/surface_grid.glsl


@dataclass(frozen=True)
class LightMapLayout:
    """Where one light's map rays go, all that a lookup needs besides τ: `mode`; `axis`,
    `tangent`, `bitangent` : the light's frame; `scale` : tan of the spot half-angle, or the
    aperture radius; `far` : m; `jitter` : the rays' offset in texels."""

    mode: int
    axis: np.ndarray
    tangent: np.ndarray
    bitangent: np.ndarray
    scale: float
    far: float
    jitter: tuple[float, float]


@dataclass(frozen=True)
class LightMap:
    """One light's map: its layout and τ (S + 1, V, U) float32."""

    layout: LightMapLayout
    tau: np.ndarray


def light_frame(lights: LightTable, i: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    axis = np.array([0.0, 0.0, 1.0]) if lights.kind[i] == LIGHT_POINT else lights.direction[i]
    t, b = orthonormal_basis(axis[None])
    return axis, t[0], b[0]


def light_mode(lights: LightTable, i: int) -> tuple[int, float]:
    """(mode, scale) of light i's map: scale is the aperture radius of a directional light,
    the tan of a spot's half-angle, 1 for a point light."""
    if lights.kind[i] == LIGHT_DIRECTIONAL:
        return MODE_DIRECTIONAL, float(lights.aperture_radius[i])
    if lights.kind[i] == LIGHT_POINT:
        return MODE_POINT, 1.0
    return MODE_SPOT, float(np.tan(np.arccos(np.clip(lights.cos_max[i], -1.0, 1.0))))


def light_rays(lights: LightTable, i: int, u: np.ndarray, v: np.ndarray
               ) -> tuple[int, np.ndarray, np.ndarray, float]:
    """(mode, origins (N, 3), directions (N, 3), scale) of light i's map rays at map
    coordinates u, v in [0, 1]."""
    axis, t, b = light_frame(lights, i)
    mode, scale = light_mode(lights, i)
    if mode == MODE_DIRECTIONAL:
        origins = (lights.position[i] + np.outer(scale * (2 * u - 1), t)
                   + np.outer(scale * (2 * v - 1), b))
        return mode, origins, np.broadcast_to(axis, origins.shape), scale
    origins = np.broadcast_to(lights.position[i], (len(u), 3))
    if mode == MODE_POINT:
        phi = 2 * np.pi * (u - 0.5)
        cos = 2 * v - 1
        sin = np.sqrt(np.maximum(0.0, 1 - cos * cos))
        dirs = (np.outer(sin * np.cos(phi), t) + np.outer(sin * np.sin(phi), b)
                + np.outer(cos, axis))
        return mode, origins, dirs, scale
    dirs = axis + np.outer(scale * (2 * u - 1), t) + np.outer(scale * (2 * v - 1), b)
    return mode, origins, dirs / np.linalg.norm(dirs, axis=1, keepdims=True), scale


def light_map_texels(base: int, shrink: float, max_texels: int | None) -> int:
    """Texels across each light's map: `base` grown by 1/shrink, at most `max_texels`."""
    texels = int(max(1, np.ceil(base / max(shrink, 1e-9))))
    return texels if max_texels is None else max(min(texels, max_texels), 1)


def build_light_maps(media: MediaTable, lights: LightTable, *, base: int, slices: int,
                     shrink: float, rng: np.random.Generator,
                     max_texels: int | None = None) -> tuple[LightMap, ...]:
    texels = light_map_texels(base, shrink, max_texels)
    maps = []
    for i in range(lights.count):
        jx, jy = rng.random(2) - 0.5
        a, b = np.meshgrid(np.arange(texels), np.arange(texels))
        u = (a.ravel() + 0.5 + jx) / texels
        v = (b.ravel() + 0.5 + jy) / texels
        mode, origins, dirs, scale = light_rays(lights, i, u, v)
        far = float(grid_exit(media, origins, dirs).max(initial=0.0))
        samples = map_samples(media, far, slices, shrink)
        table = march_table(media, np.ascontiguousarray(origins), np.ascontiguousarray(dirs),
                            np.full(len(u), far), samples=samples, offset=float(rng.random()),
                            far=np.full(len(u), far))
        tau = table.tau.T.reshape(-1, texels, texels).astype(np.float32)
        axis, t, bt = light_frame(lights, i)
        maps.append(LightMap(LightMapLayout(mode, axis, t, bt, scale, far,
                                            (float(jx), float(jy))), tau))
    return tuple(maps)
