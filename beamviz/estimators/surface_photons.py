"""Indirect light on diffuse surfaces seen by the camera, from surface photons (the CPU
reference of the GPU's surface photon splat, beamviz/gpu/passes/surface_photons.py).

At a visible diffuse point x with normal n (turned toward the viewer) and albedo ρ:

    L(x) = (ρ/π) Σ_i K_r(|x − x_i|) Φ_i   over photons with n_i · n > NORMAL_COS_MIN,

the photon-mapping radiance estimate for a Lambertian BRDF ρ/π (Jensen; the course's surface
rule): Φ_i is photon i's incident flux, K_r the normalised 2D disc kernel (box 1/(πr²) or
Epanechnikov (2/(πr²))(1 − d²/r²), estimators/common.kernel_2d). The distance is the 3D one,
which on a plane is the distance in the tangent plane; the normal test keeps photons of the
other side of a thin wall, or of the other face at a corner, out of the disc. The caller
multiplies by the camera leg's transmittance Tr(eye→x), as for direct light.

Photons are found through a uniform hash grid of cells no smaller than r, so each query
point looks in its own cell and the 26 around it; pairs are evaluated in chunks.
"""

from __future__ import annotations

import numpy as np

from beamviz.beams import SurfacePhotonBatch
from beamviz.estimators.common import PAIRS_PER_CHUNK, accumulate, kernel_2d
from beamviz.numerics import NORMAL_COS_MIN
from beamviz.raycast import MISS
from beamviz.scene.prepare import DIFFUSE, PreparedScene

MAX_CELLS_PER_AXIS = 1 << 20  # the grid's cells get wider (never narrower than r) past this

_OFFSETS = np.array([(i, j, k) for i in (-1, 0, 1) for j in (-1, 0, 1) for k in (-1, 0, 1)])


def photon_radiance(prepared: PreparedScene, hit_point: np.ndarray, hit_triangle: np.ndarray,
                    view_dir: np.ndarray, photons: SurfacePhotonBatch, radius: float,
                    kernel: str) -> np.ndarray:
    """Outgoing radiance (N, 3) toward the camera from surface photons (module docstring),
    not yet attenuated along the camera ray.

    hit_point : (N, 3) float64; hit_triangle : (N,) int (MISS for none); view_dir : (N, 3)
    camera ray directions (toward the surface); radius : the pass's kernel radius r, m.
    """
    n = len(hit_point)
    out = np.zeros((n, 3))
    if len(photons) == 0 or n == 0:
        return out
    hit = hit_triangle != MISS
    surf = np.where(hit, prepared.triangle_surface[np.where(hit, hit_triangle, 0)], 0)
    idx = np.flatnonzero(hit & (prepared.surfaces.kind[surf] == DIFFUSE))
    if len(idx) == 0:
        return out
    normal = prepared.triangle_normal[hit_triangle[idx]]
    front = np.einsum("nc,nc->n", normal, view_dir[idx]) < 0
    n_view = np.where(front[:, None], normal, -normal)
    query = hit_point[idx]
    gathered = np.zeros((len(idx), 3))
    for q, p in _pairs(query, photons["position"], radius):
        delta = query[q] - photons["position"][p]
        d2 = np.einsum("nc,nc->n", delta, delta)
        same_side = np.einsum("nc,nc->n", n_view[q], photons["normal"][p]) > NORMAL_COS_MIN
        weight = kernel_2d(d2, radius, kernel) * same_side
        accumulate(gathered, q, weight[:, None] * photons["power"][p])
    out[idx] = prepared.surfaces.albedo[surf[idx]] / np.pi * gathered
    return out


def _pairs(query: np.ndarray, position: np.ndarray, radius: float):
    """Yield (query index (P,), photon index (P,)) chunks holding every pair closer than
    `radius` (a superset: the cells' neighbourhood), from a uniform grid of the photons."""
    lo = np.minimum(query.min(axis=0), position.min(axis=0))
    hi = np.maximum(query.max(axis=0), position.max(axis=0))
    cell = max(radius, float(np.max(hi - lo)) / (MAX_CELLS_PER_AXIS - 2))
    dims = np.floor((hi - lo) / cell).astype(np.int64) + 3  # one spare cell on each side

    def cells(x: np.ndarray) -> np.ndarray:
        return np.floor((x - lo) / cell).astype(np.int64) + 1

    def key(c: np.ndarray) -> np.ndarray:
        return c[:, 0] + dims[0] * (c[:, 1] + dims[1] * c[:, 2])

    photon_key = key(cells(position))
    order = np.argsort(photon_key, kind="stable")
    sorted_key = photon_key[order]
    query_cell = cells(query)
    # Queries per chunk so that the expected pairs stay near PAIRS_PER_CHUNK.
    per_query = max(1.0, 27.0 * len(position) / max(len(np.unique(photon_key)), 1))
    step = max(1, int(PAIRS_PER_CHUNK / per_query))
    for start in range(0, len(query), step):
        qc = query_cell[start:start + step]
        qs, ps = [], []
        for offset in _OFFSETS:
            k = key(qc + offset)
            first = np.searchsorted(sorted_key, k, side="left")
            count = np.searchsorted(sorted_key, k, side="right") - first
            total = int(count.sum())
            if total == 0:
                continue
            q = np.repeat(np.arange(len(qc)), count)
            begin = np.repeat(first - (np.cumsum(count) - count), count)
            qs.append(q + start)
            ps.append(order[begin + np.arange(total)])
        if qs:
            yield np.concatenate(qs), np.concatenate(ps)
