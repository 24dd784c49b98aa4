"""Delta (Woodcock) tracking and ray-marched optical depth in grid media (grey σt).

Delta tracking draws tentative collisions against the medium's majorant σ̄ = σt·max(density)
and accepts one with probability σt(x)/σ̄, which samples the true free-flight distribution
without ever evaluating the transmittance; the light paths then carry short beams whose
Tr_b/pdf ratio is exactly 1 (docs/theory.md §2.11). A path's tentative collisions draw from
its own counter-based stream (`rng.path_stream`: the pass, the path and the wavefront step),
so `track_path` runs inside the shooter's step kernel, on every thread, and the collisions
do not depend on how the paths are cut into ranges.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from beamviz.scene.prepare import MediaTable
from beamviz.shoot.media import slab_span
from beamviz.shoot.rng import path_exponential, path_stream, path_uniform

# A path's numbers in a step (rng.path_stream): 0-5 are the step's own (kernels.step: the
# free flight, the new direction, the Fresnel choice, roulette), delta tracking's follow.
FIRST_TRACKING_NUMBER = 6
MAX_TENTATIVE = 100_000  # tentative collisions per path before giving up (never reached
#                          unless the majorant is far above the density everywhere)


def delta_track(media: MediaTable, medium: np.ndarray, origins: np.ndarray,
                directions: np.ndarray, tmax: np.ndarray, key: int, *,
                paths: np.ndarray | None = None, step: int = 0,
                tally: dict[str, int] | None = None) -> np.ndarray:
    """Collision distances (N,) in grid media, inf where the path reaches tmax first: the
    rays' `track_path`, row i as light path paths[i] (default i) of wavefront step `step` of
    the pass whose key is `key` (`rng.pass_key`), as the shooter's kernel tracks them.

    tally : if given, gets "tentative" (tentative collisions drawn) and "outside" (paths
        with none of their box ahead) added.
    """
    n = len(origins)
    paths = np.arange(n) if paths is None else np.ascontiguousarray(paths, np.int64)
    out = np.empty(n)
    voxels, offsets, shapes = media.grid_voxels
    tentative, outside = _track(
        np.uint64(key), step, paths, np.ascontiguousarray(tmax, float),
        np.ascontiguousarray(origins, float), np.ascontiguousarray(directions, float),
        np.ascontiguousarray(medium, np.int64), np.ascontiguousarray(media.majorant, float),
        np.ascontiguousarray(media.sigma_t, float), voxels, offsets, shapes,
        np.ascontiguousarray(media.grid_min, float), np.ascontiguousarray(media.grid_max, float),
        out)
    if tally is not None:
        tally["tentative"] = tally.get("tentative", 0) + tentative
        tally["outside"] = tally.get("outside", 0) + outside
    return out


_jit = numba.njit(cache=True, error_model="numpy")  # x / 0 is ±inf or nan, as in numpy


@numba.njit(cache=True, inline="always")
def _axis(p, lo, hi, n):
    """One axis of `scene.density.trilinear`: (i0, i1, fraction), i0 = -1 outside the box."""
    u = (p - lo) / (hi - lo)
    if not (u >= 0.0 and u <= 1.0):
        return -1, 0, 0.0
    c = min(max(u * n - 0.5, 0.0), n - 1)
    i0 = min(math.floor(c), n - 1)
    return i0, min(i0 + 1, n - 1), c - i0


@numba.njit(cache=True, inline="always")
def _density(voxels, offset, shape, box_min, box_max, x, y, z):
    """`scene.density.trilinear` at one point, in its order of operations (scalars only:
    inlined into the tracking loop, nothing allocated per lookup)."""
    a0, a1, fa = _axis(x, box_min[0], box_max[0], shape[0])
    b0, b1, fb = _axis(y, box_min[1], box_max[1], shape[1])
    c0, c1, fc = _axis(z, box_min[2], box_max[2], shape[2])
    if a0 < 0 or b0 < 0 or c0 < 0:
        return 0.0
    out = 0.0
    for corner in range(8):
        i, wa = (a1, fa) if corner & 1 else (a0, 1.0 - fa)
        j, wb = (b1, fb) if corner & 2 else (b0, 1.0 - fb)
        k, wc = (c1, fc) if corner & 4 else (c0, 1.0 - fc)
        out += ((1.0 * wa) * wb) * wc * voxels[offset + (i * shape[1] + j) * shape[2] + k]
    return out


@numba.njit(cache=True, inline="always", error_model="numpy")
def track_path(stream, tmax, m, o0, o1, o2, d0, d1, d2, majorant, sigma_t, voxels, offsets,
               shapes, grid_min, grid_max):
    """Delta tracking of the ray o + t d in grid medium m up to tmax, drawing from `stream`
    (`rng.path_stream`; numbers FIRST_TRACKING_NUMBER + 2k and + 2k + 1 for tentative
    collision k): (the collision distance, inf if the ray reaches tmax first; tentative
    collisions drawn; 1 if none of the grid box is ahead, else 0).

    Tracking runs only where the ray is inside its medium's grid box (`media.box_span`): the
    density is zero outside it, so no tentative collision there could be accepted. This
    also ends at once a path whose medium id is stale (it left the box through a crack in
    the geometry, and `tmax` may be inf), which would otherwise draw MAX_TENTATIVE rejected
    collisions."""
    near, far = -np.inf, np.inf
    near, far = slab_span(near, far, grid_min[m, 0], grid_max[m, 0], o0, d0)
    near, far = slab_span(near, far, grid_min[m, 1], grid_max[m, 1], o1, d1)
    near, far = slab_span(near, far, grid_min[m, 2], grid_max[m, 2], o2, d2)
    t = max(near, 0.0)
    end = min(tmax, far)
    if not end > t:
        return np.inf, 0, 1
    bound = majorant[m]
    if not bound > 0:
        return np.inf, 0, 0
    for k in range(MAX_TENTATIVE):
        t += path_exponential(stream, FIRST_TRACKING_NUMBER + 2 * k) / bound
        if not t < end:
            return np.inf, k + 1, 0
        density = _density(voxels, offsets[m], shapes[m], grid_min[m], grid_max[m],
                           o0 + d0 * t, o1 + d1 * t, o2 + d2 * t)
        accept = path_uniform(stream, FIRST_TRACKING_NUMBER + 2 * k + 1)
        if accept * bound < sigma_t[m, 0] * density:
            return t, k + 1, 0
    return np.inf, MAX_TENTATIVE, 0


@_jit
def _track(key, step, paths, tmax, origins, directions, medium, majorant, sigma_t, voxels,
           offsets, shapes, grid_min, grid_max, out):
    """delta_track's loop (into out): returns (tentative collisions, paths outside)."""
    tentative = 0
    outside = 0
    for i in range(len(origins)):
        out[i], drawn, missed = track_path(
            path_stream(key, paths[i], step), tmax[i], medium[i], origins[i, 0],
            origins[i, 1], origins[i, 2], directions[i, 0], directions[i, 1],
            directions[i, 2], majorant, sigma_t, voxels, offsets, shapes, grid_min, grid_max)
        tentative += drawn
        outside += missed
    return tentative, outside


def grid_sigma_t(media: MediaTable, points: np.ndarray) -> np.ndarray:
    """Grey σt (N,) of all grid media at world points (N, 3) (zero outside their boxes;
    media boxes never overlap, so at most one contributes)."""
    out = np.zeros(len(points))
    for m in np.flatnonzero(media.heterogeneous):
        out += media.sigma_t[m, 0] * media.density(int(m), points)
    return out


def march_optical_depth(media: MediaTable, origins: np.ndarray, directions: np.ndarray,
                        t0: np.ndarray, t1: np.ndarray, *, step: float,
                        offset: float = 0.5) -> np.ndarray:
    """∫σt dt of the grid media over [t0, t1] (N,) along each ray, by the midpoint rule with
    steps of about `step` (each interval split into whole steps) shifted by `offset` in
    [0, 1) of a step (a random offset per pass makes the estimate unbiased on average)."""
    length = np.maximum(t1 - t0, 0.0)
    steps = np.maximum(np.ceil(length / step).astype(np.int64), 1)
    total = np.zeros(len(origins))
    for k in range(int(steps.max(initial=0))):
        alive = k < steps
        h = length[alive] / steps[alive]
        t = t0[alive] + (k + offset) * h
        points = origins[alive] + directions[alive] * t[:, None]
        total[alive] += h * grid_sigma_t(media, points)
    return total


def march_step(media: MediaTable, fraction: float = 0.5) -> float:
    """A ray-marching step of `fraction` of the smallest voxel side of any grid medium."""
    sides = [np.min((media.grid_max[m] - media.grid_min[m]) / np.array(grid.shape))
             for m, grid in enumerate(media.grids) if grid is not None]
    return fraction * float(min(sides)) if sides else np.inf


def grid_exit(media: MediaTable, origins: np.ndarray, directions: np.ndarray) -> np.ndarray:
    """Distance (N,) at which each ray has left every grid box for good (0 if it meets
    none)."""
    far = np.zeros(len(origins))
    for m in np.flatnonzero(media.heterogeneous):
        with np.errstate(divide="ignore", invalid="ignore"):
            t1 = (media.grid_min[m] - origins) / directions
            t2 = (media.grid_max[m] - origins) / directions
        t_near = np.nanmax(np.minimum(t1, t2), axis=1)
        t_far = np.nanmin(np.maximum(t1, t2), axis=1)
        hit = (t_far >= np.maximum(t_near, 0.0))
        far = np.where(hit, np.maximum(far, t_far), far)
    return far
