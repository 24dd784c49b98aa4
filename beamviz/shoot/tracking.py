"""Delta (Woodcock) tracking and ray-marched optical depth in grid media (grey σt).

Delta tracking draws tentative collisions against the medium's majorant σ̄ = σt·max(density)
and accepts one with probability σt(x)/σ̄, which samples the true free-flight distribution
without ever evaluating the transmittance; the light paths then carry short beams whose
Tr_b/pdf ratio is exactly 1 (docs/theory.md §2.11).
"""

from __future__ import annotations

import numpy as np

from beamviz.scene.prepare import MediaTable
from beamviz.shoot.media import box_span

MAX_TENTATIVE = 100_000  # tentative collisions per path before giving up (never reached
#                          unless the majorant is far above the density everywhere)


def delta_track(media: MediaTable, medium: np.ndarray, origins: np.ndarray,
                directions: np.ndarray, tmax: np.ndarray, rng: np.random.Generator,
                tally: dict[str, int] | None = None) -> np.ndarray:
    """Collision distances (N,) in grid media, inf where the path reaches tmax first.

    Tracking runs only where the ray is inside its medium's grid box: the density is zero
    outside it, so no tentative collision there could be accepted. This also ends at once a
    path whose medium id is stale (it left the box through a crack in the geometry, and
    `tmax` may be inf), which would otherwise draw MAX_TENTATIVE rejected collisions.

    tally : if given, gets "tentative" (tentative collisions drawn), "rounds" (iterations
    of the loop, the longest path's count) and "outside" (paths with none of their box
    ahead) added.
    """
    n = len(origins)
    out = np.full(n, np.inf)
    majorant = media.majorant[medium]
    near, far = box_span(media.grid_min[medium], media.grid_max[medium], origins, directions)
    t = np.maximum(near, 0.0)  # zero density before the box: skipping it changes nothing
    end = np.minimum(tmax, far)
    ahead = end > t
    active = np.flatnonzero((majorant > 0) & ahead)
    rounds = tentative = 0
    for _ in range(MAX_TENTATIVE):
        if len(active) == 0:
            break
        rounds += 1
        tentative += len(active)
        u = rng.random((len(active), 2))
        t[active] += -np.log1p(-u[:, 0]) / majorant[active]
        inside = t[active] < end[active]
        active, u = active[inside], u[inside]
        points = origins[active] + directions[active] * t[active, None]
        sigma_t = media.sigma_t[medium[active], 0] * media.grid_density(medium[active], points)
        accept = u[:, 1] * majorant[active] < sigma_t
        out[active[accept]] = t[active[accept]]
        active = active[~accept]
    if tally is not None:
        tally["tentative"] = tally.get("tentative", 0) + tentative
        tally["rounds"] = max(tally.get("rounds", 0), rounds)
        tally["outside"] = tally.get("outside", 0) + int((~ahead).sum())
    return out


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
