"""Rays walked through invisible medium boundaries to the first visible surface.

Camera rays and shadow rays both need the list of media they cross on the way (for
transmittance, docs/theory.md §1 Tr = exp(-∫σt)), and they stop at the first surface that is not
a NULL interface.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from beamviz.raycast import MISS
from beamviz.scene.prepare import NULL, VACUUM, PreparedScene

MAX_CROSSINGS = 8  # invisible boundaries crossed by one ray before it is cut short
FAR = 1e30  # stands for "no end" inside boundary_t, so interval lengths never read inf - inf


@dataclass(frozen=True)
class Walk:
    """Media crossed by N rays.

    boundary_t : (N, K + 1) float64, interval ends along each ray: boundary_t[:, 0] = 0 and the
        last valid entry is `end_t` (FAR where that is infinite); unused entries repeat it.
    medium : (N, K) int, medium id of each interval (VACUUM where none or unused).
    end_t : (N,) float64, distance to the first visible surface (or tmax; inf if none).
    end_triangle : (N,) int, triangle hit at `end_t` (MISS if none).
    """

    boundary_t: np.ndarray
    medium: np.ndarray
    end_t: np.ndarray
    end_triangle: np.ndarray

    def optical_depth(self, sigma_t: np.ndarray, t: np.ndarray) -> np.ndarray:
        """Optical depth (N, 3) from each ray's origin to distance t (N,), given σt (M, 3)."""
        lengths = np.clip(t[:, None] - self.boundary_t[:, :-1], 0.0,
                          np.diff(self.boundary_t, axis=1))
        sig = _sigma_of(sigma_t, self.medium)
        return np.einsum("nk,nkc->nc", lengths, sig)

    def cumulative_depth(self, sigma_t: np.ndarray) -> np.ndarray:
        """Optical depth (N, K + 1, 3) at each interval boundary."""
        lengths = np.diff(self.boundary_t, axis=1)
        sig = _sigma_of(sigma_t, self.medium)
        steps = lengths[:, :, None] * sig
        return np.concatenate([np.zeros_like(steps[:, :1]), np.cumsum(steps, axis=1)], axis=1)


def _sigma_of(sigma_t: np.ndarray, medium: np.ndarray) -> np.ndarray:
    table = np.concatenate([sigma_t, np.zeros((1, 3))])  # index -1 (vacuum) -> zeros
    return table[medium]


def walk(prepared: PreparedScene, origins: np.ndarray, directions: np.ndarray,
         start_medium: np.ndarray, tmax: np.ndarray | float = np.inf,
         max_crossings: int = MAX_CROSSINGS) -> Walk:
    """Walk rays from `origins` along unit `directions`, through NULL surfaces, to the first
    visible surface or `tmax`.

    start_medium : (N,) int, the medium each ray starts in.
    """
    n = len(origins)
    tmax = np.broadcast_to(np.asarray(tmax, float), (n,)).copy()
    boundary = np.zeros((n, max_crossings + 1))
    medium = np.full((n, max_crossings), VACUUM, dtype=np.int64)
    end_t = tmax.copy()
    end_tri = np.full(n, MISS, dtype=np.int64)
    current = np.asarray(start_medium, np.int64).copy()
    travelled = np.zeros(n)
    active = np.arange(n)
    eps = prepared.ray_epsilon
    surfaces = prepared.surfaces
    for k in range(max_crossings):
        if len(active) == 0:
            break
        o = origins[active] + directions[active] * travelled[active, None]
        t, tri = prepared.engine.intersect(o, directions[active], tmax[active] - travelled[active])
        medium[active, k] = current[active]
        hit = tri != MISS
        surf = prepared.triangle_surface[np.where(hit, tri, 0)]
        invisible = hit & (surfaces.kind[surf] == NULL)
        stop = ~invisible
        # Rays that stop: record the end; the rest cross into the medium behind the boundary.
        idx = active[stop]
        end_t[idx] = np.where(hit[stop], travelled[idx] + t[stop], tmax[idx])
        end_tri[idx] = tri[stop]
        boundary[idx, k + 1:] = end_t[idx, None]
        go = active[invisible]
        tri_go = tri[invisible]
        travelled[go] += t[invisible]
        boundary[go, k + 1] = travelled[go]
        to_front = np.einsum("nc,nc->n", prepared.triangle_normal[tri_go], directions[go]) > 0
        travelled[go] += eps
        current[go] = prepared.medium_across(prepared.triangle_surface[tri_go], to_front,
                                             origins[go] + directions[go] * travelled[go, None])
        active = go
    # Rays still crossing after max_crossings are cut where they are.
    end_t[active] = travelled[active]
    boundary[active, -1] = travelled[active]
    # A boundary crossed within epsilon of tmax must not poke past the ray's end.
    np.minimum(boundary, np.minimum(end_t, FAR)[:, None], out=boundary)
    return Walk(boundary, medium, end_t, end_tri)
