"""The ray engine: Embree (through embreex) over the prepared scene's triangles.

Embree works in float32, so the triangles are stored relative to the centre of their bounds
(precision then follows the scene's size, not its distance from the origin, docs/theory.md §6)
and rays are cast from origins nudged off their surface by the scene's ray epsilon; every
caller gets float64 distances back.
"""

from __future__ import annotations

import numba
import numpy as np
from embreex import mesh_construction, rtcore_scene

MISS = -1


@numba.njit(cache=True, nogil=True)
def _local_rays(origins, directions, centre, o32, d32):
    """Rays in Embree's float32 frame: origins relative to `centre`, as
    ``np.float32(origins - centre)``; directions (N or 1 rows) rounded to float32."""
    for i in range(len(origins)):
        for k in range(3):
            o32[i, k] = origins[i, k] - centre[k]
    for i in range(len(directions)):
        for k in range(3):
            d32[i, k] = directions[i, k]


@numba.njit(cache=True, nogil=True)
def _unpack_hits(tfar, geom, prim, t, tri):
    """Embree's answers as float64 distances (inf) and triangle indices (MISS) where
    nothing was hit."""
    for i in range(len(t)):
        if geom[i] >= 0:
            t[i] = tfar[i]
            tri[i] = prim[i]
        else:
            t[i] = np.inf
            tri[i] = MISS


class RayEngine:
    """Nearest-hit queries against a fixed set of triangles.

    Parameters
    ----------
    triangles : (T, 3, 3) float64
        Triangle corners in world space.
    """

    def __init__(self, triangles: np.ndarray) -> None:
        self.triangle_count = len(triangles)
        self._scene = None
        self.centre = np.zeros(3)
        if self.triangle_count:
            corners = triangles.reshape(-1, 3)
            self.centre = 0.5 * (corners.min(axis=0) + corners.max(axis=0))
            local = np.ascontiguousarray(triangles - self.centre, np.float32)
            self._scene = rtcore_scene.EmbreeScene()
            mesh_construction.TriangleMesh(self._scene, local)

    def intersect(self, origins: np.ndarray, directions: np.ndarray,
                  tmax: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Nearest hit of each ray.

        Parameters
        ----------
        origins, directions : (N, 3) float64
            Ray origins and unit directions (directions may be one row, for all rays).
        tmax : (N,) float64, optional
            Hits beyond this distance are ignored.

        Returns
        -------
        t : (N,) float64, distance to the hit, ``inf`` where nothing was hit.
        triangle : (N,) int64, index of the hit triangle, `MISS` (-1) where nothing was hit.
        """
        origins = np.asarray(origins, float)
        directions = np.asarray(directions, float)
        n = len(origins)
        if n == 0 or self._scene is None:
            return np.full(n, np.inf), np.full(n, MISS, dtype=np.int64)
        o = np.empty((n, 3), np.float32)
        d = np.empty((len(directions), 3), np.float32)  # one row: the same for every ray
        _local_rays(origins, directions, self.centre, o, d)
        if tmax is None:
            result = self._scene.run(o, d, output=1)
        else:
            far = np.ascontiguousarray(np.minimum(tmax, 3e37), np.float32)
            result = self._scene.run(o, d, dists=far, output=1)
        t, tri = np.empty(n), np.empty(n, np.int64)
        _unpack_hits(result["tfar"], result["geomID"], result["primID"], t, tri)
        return t, tri
