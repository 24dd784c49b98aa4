"""The acceleration structure of the CPU estimators: camera rays binned on the image plane.

Every camera ray starts at the same eye, so "which rays pass within ρ of this point" is a
question about directions. The rays are projected gnomonically onto the plane one unit in
front of the eye (frame f = their mean direction, e1, e2): X = d·e1/(d·f), Y = d·e2/(d·f),
and binned into a uniform 2D grid sorted row by row (a CSR table), as Tungsten's frustum
binner does for beams (docs/theory.md §4.2).

Bound [D]: a ray whose plane point differs by δ from a sphere centre's projection
(X_c/z_c, Y_c/z_c), z_c = (c - eye)·f > 0, passes at least z_c |δ| / W from the centre,
W = max_rays |d|/(d·f). So only rays with |δ| < ρ W / z_c can come within ρ; spheres that
straddle the eye plane (z_c ≤ 0 < z_c + ρ) take every ray; spheres behind it none.

Photon points are spheres of radius r. A beam is a capsule: it is clipped (Liang–Barsky)
to the rays' frustum grown by r, then cut into pieces (≥ PIECE_RADII·r, and about
PIECE_CELLS grid cells long at their nearest depth). A line projects to a line, so the rays
within r of a piece lie in the box of its two projected ends grown by r W / z_min; the
(ray, beam) candidates of a beam's pieces are merged without duplicates. Candidates are a
superset; each estimator then applies its exact support test. Directions spread wider than
d·f < MIN_FORWARD (> 78° off their mean) fall back to testing every pair.

Camera segments after a mirror or a dielectric (docs/theory.md §12) share no eye. For them,
`segment_pairs` cuts both the segments and the beams into pieces no longer than L and
finds the pieces whose centres lie within L + r of each other with a k-d tree (scipy): two
points of two pieces are at most L/2 from their centres, so every pair of segments that
comes within r is listed (and some that do not).

Measured (spotlight_fog, 128×128, one pass): 50.6k points, 0.2–0.5 s per point estimator
against ~125 s for all pairs; 26k beams, 9.4M candidates for 3.1M surviving pairs out of
428M, 4–12 s per beam estimator against 40–50 s for all pairs (docs/estimators.md).
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
from scipy.spatial import cKDTree

MIN_FORWARD = 0.2  # rays with d·f below this (> 78° off the mean) disable the grid
RAYS_PER_CELL = 4  # target occupancy of a grid cell
PIECE_RADII = 8.0  # beam pieces are at least this many radii long
MAX_PIECES = 256  # pieces per beam at most (very long beams get longer pieces)
PIECE_CELLS = 2.0  # or as long as this many grid cells seen at the piece's nearest depth
CANDIDATES_PER_CHUNK = 1 << 20  # candidate pairs yielded at once
OWNER_TABLE = 1 << 22  # int64 entries of the duplicate-merging table (32 MB)
MAX_SEGMENT_PIECES = 1 << 21  # pieces of segments and beams together (longer pieces beyond)
QUERY_PIECES = 1 << 15  # segment pieces queried against the beam tree at once


class RayBins:
    """Camera rays from one eye binned by direction (see the module docstring).

    eye : (3,) float64; directions : (R, 3) float64 unit vectors.
    """

    def __init__(self, eye: np.ndarray, directions: np.ndarray, *,
                 rays_per_cell: int = RAYS_PER_CELL) -> None:
        self.eye = np.asarray(eye, float)
        self.n_rays = len(directions)
        mean = directions.sum(axis=0)
        norm = np.linalg.norm(mean)
        self.usable = self.n_rays > 0 and norm > 0
        if not self.usable:
            return
        f = mean / norm
        helper = np.array([1.0, 0.0, 0.0]) if abs(f[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        e1 = np.cross(f, helper)
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(f, e1)
        self.frame = np.stack([e1, e2, f])
        local = directions @ self.frame.T
        if local[:, 2].min() < MIN_FORWARD:
            self.usable = False
            return
        self.w_max = float((1.0 / local[:, 2]).max())
        gx, gy = local[:, 0] / local[:, 2], local[:, 1] / local[:, 2]
        self.x0, self.y0 = gx.min(), gy.min()
        span_x = max(gx.max() - self.x0, 1e-12)
        span_y = max(gy.max() - self.y0, 1e-12)
        cells = max(1.0, self.n_rays / rays_per_cell)
        aspect = span_x / span_y
        self.nx = int(np.clip(round(np.sqrt(cells * aspect)), 1, 4096))
        self.ny = int(np.clip(round(np.sqrt(cells / aspect)), 1, 4096))
        # Cells a hair wider than span/n so the extreme rays fall inside the last cell.
        self.cw = span_x * (1 + 1e-9) / self.nx + 1e-300
        self.ch = span_y * (1 + 1e-9) / self.ny + 1e-300
        ix = np.minimum(((gx - self.x0) / self.cw).astype(np.int64), self.nx - 1)
        iy = np.minimum(((gy - self.y0) / self.ch).astype(np.int64), self.ny - 1)
        cell = iy * self.nx + ix
        self.order = np.argsort(cell, kind="stable")
        self.starts = np.searchsorted(cell[self.order], np.arange(self.nx * self.ny + 1))

    # --- footprints -------------------------------------------------------------------

    def _cells(self, xlo, xhi, ylo, yhi, visible):
        """Cell rectangles (i0, i1, j0, j1) covering plane boxes, and their row count
        (0 for boxes off the grid or not visible)."""
        def index(v, origin, size, n):
            return np.floor(np.clip((v - origin) / size, -1, n)).astype(np.int64)
        i0, i1 = index(xlo, self.x0, self.cw, self.nx), index(xhi, self.x0, self.cw, self.nx)
        j0, j1 = index(ylo, self.y0, self.ch, self.ny), index(yhi, self.y0, self.ch, self.ny)
        visible = visible & (i1 >= 0) & (i0 < self.nx) & (j1 >= 0) & (j0 < self.ny)
        i0, j0 = np.maximum(i0, 0), np.maximum(j0, 0)
        i1, j1 = np.minimum(i1, self.nx - 1), np.minimum(j1, self.ny - 1)
        return i0, i1, j0, j1, np.where(visible, j1 - j0 + 1, 0)

    def _footprints(self, centres: np.ndarray, rho: np.ndarray):
        """Cell rectangles of spheres (centre, ρ): the plane disc |δ| < ρ W / z_c."""
        rel = (centres - self.eye) @ self.frame.T
        z = rel[:, 2]
        zz = np.maximum(z, rho * 1e-6)  # z ≤ 0 < z + ρ: the huge footprint takes every ray
        half = rho * self.w_max / zz
        cx, cy = rel[:, 0] / zz, rel[:, 1] / zz
        return self._cells(cx - half, cx + half, cy - half, cy + half, z > -rho)

    def _segment_footprints(self, p0: np.ndarray, p1: np.ndarray, radius: float):
        """Cell rectangles of capsules around segments p0–p1 (world space, clipped to
        z ≥ -r): a line projects to a line, so the rays within r of the segment lie in
        the box of its two projected ends grown by r W / z_min (every ray if z_min ≤ 0)."""
        a = (p0 - self.eye) @ self.frame.T
        b = (p1 - self.eye) @ self.frame.T
        z_min = np.minimum(a[:, 2], b[:, 2])
        near = z_min <= radius * 1e-6
        za, zb = np.maximum(a[:, 2], radius * 1e-6), np.maximum(b[:, 2], radius * 1e-6)
        half = np.where(near, np.inf, radius * self.w_max / np.maximum(z_min, radius * 1e-6))
        ax, ay, bx, by = a[:, 0] / za, a[:, 1] / za, b[:, 0] / zb, b[:, 1] / zb
        big = 1e300
        xlo = np.where(near, -big, np.minimum(ax, bx) - half)
        xhi = np.where(near, big, np.maximum(ax, bx) + half)
        ylo = np.where(near, -big, np.minimum(ay, by) - half)
        yhi = np.where(near, big, np.maximum(ay, by) + half)
        return self._cells(xlo, xhi, ylo, yhi, np.maximum(a[:, 2], b[:, 2]) > -radius)

    def _expand(self, prim: np.ndarray, i0, i1, j0, rows) -> tuple[np.ndarray, np.ndarray]:
        """(ray, primitive) candidates of the rectangles of primitives `prim`."""
        n_rows = rows[prim]
        owner = np.repeat(prim, n_rows)
        first = np.cumsum(n_rows) - n_rows
        row = j0[owner] + (np.arange(len(owner)) - np.repeat(first, n_rows))
        a = self.starts[row * self.nx + i0[owner]]
        b = self.starts[row * self.nx + i1[owner] + 1]
        count = b - a
        who = np.repeat(owner, count)
        firsts = np.cumsum(count) - count
        idx = np.repeat(a - firsts, count) + np.arange(int(count.sum()))
        return self.order[idx], who

    def _row_counts(self, i0, i1, j0, j1, rows) -> np.ndarray:
        """Candidate count per sphere, from a summed-area table of ray counts per cell."""
        counts = np.diff(self.starts).reshape(self.ny, self.nx)
        sat = np.zeros((self.ny + 1, self.nx + 1), np.int64)
        sat[1:, 1:] = counts.cumsum(0).cumsum(1)
        ok = rows > 0
        j1c = np.where(ok, j1 + 1, j0)
        total = sat[j1c, i1 + 1] - sat[j0, i1 + 1] - sat[j1c, i0] + sat[j0, i0]
        return np.where(ok, total, 0)

    def sphere_pairs(self, centres: np.ndarray, radius: np.ndarray | float
                     ) -> Iterator[tuple[np.ndarray, np.ndarray]]:
        """Chunks of candidate (ray, sphere) index pairs: every ray that passes within
        `radius` of a centre (N, 3) is listed with it (and some that do not)."""
        n = len(centres)
        rho = np.broadcast_to(np.asarray(radius, float), (n,))
        if n == 0 or self.n_rays == 0:
            return
        if not self.usable:
            yield from _all_pairs(self.n_rays, n)
            return
        i0, i1, j0, j1, rows = self._footprints(centres, rho)
        cost = self._row_counts(i0, i1, j0, j1, rows)
        for chunk in _chunks(cost):
            yield self._expand(chunk, i0, i1, j0, rows)

    # --- beams --------------------------------------------------------------------------

    def _clip(self, origin, direction, length, radius):
        """Clip segments to the rays' frustum grown by `radius` (Liang–Barsky on v): the
        four side planes of the grid's extent moved out by r, and z ≥ -r. Returns the
        kept range [v_in, v_out] (empty when v_in ≥ v_out) and the smallest depth z ≥ 0
        on it."""
        rel_o = (origin - self.eye) @ self.frame.T
        rel_d = direction @ self.frame.T
        v_in = np.zeros(len(origin))
        v_out = np.array(length, float)
        x1 = self.x0 + self.cw * self.nx
        y1 = self.y0 + self.ch * self.ny
        # Half-spaces n·p ≤ c in the (e1, e2, f) frame.
        planes = [((0.0, 0.0, -1.0), radius),
                  ((1.0, 0.0, -x1), radius * np.hypot(1.0, x1)),
                  ((-1.0, 0.0, self.x0), radius * np.hypot(1.0, self.x0)),
                  ((0.0, 1.0, -y1), radius * np.hypot(1.0, y1)),
                  ((0.0, -1.0, self.y0), radius * np.hypot(1.0, self.y0))]
        for normal, c in planes:
            nv = np.asarray(normal)
            start = rel_o @ nv - c  # ≤ 0 inside
            rate = rel_d @ nv
            safe = np.where(rate == 0, 1.0, rate)
            cross = -start / safe
            v_out = np.where(rate > 0, np.minimum(v_out, cross), v_out)
            v_in = np.where(rate < 0, np.maximum(v_in, cross), v_in)
            v_out = np.where((rate == 0) & (start > 0), -1.0, v_out)
        z_a = rel_o[:, 2] + rel_d[:, 2] * v_in
        z_b = rel_o[:, 2] + rel_d[:, 2] * v_out
        z_near = np.maximum(np.minimum(z_a, z_b), 0.0)
        return v_in, v_out, z_near

    def segment_pairs(self, origin: np.ndarray, direction: np.ndarray, length: np.ndarray,
                      radius: float) -> Iterator[tuple[np.ndarray, np.ndarray]]:
        """Chunks of candidate (ray, beam) pairs, each pair once: every ray that comes
        within `radius` of a segment origin + v direction, 0 ≤ v ≤ length, is listed."""
        n = len(origin)
        if n == 0 or self.n_rays == 0:
            return
        if not self.usable:
            yield from _all_pairs(self.n_rays, n)
            return
        v_in, v_out, z_near = self._clip(origin, direction, length, radius)
        span = np.maximum(v_out - v_in, 0.0)
        # Pieces projecting to about PIECE_CELLS grid cells at their nearest depth (at least
        # PIECE_RADII radii, at most MAX_PIECES per beam): long enough to be few, short
        # enough that the box of a diagonal piece stays tight.
        piece_len = np.maximum.reduce([np.full(n, PIECE_RADII * radius), span / MAX_PIECES,
                                       PIECE_CELLS * min(self.cw, self.ch) * z_near])
        pieces = np.where(span > 0, np.ceil(span / piece_len), 0).astype(np.int64)
        piece_len = span / np.maximum(pieces, 1)
        beam = np.repeat(np.arange(n), pieces)
        first = np.cumsum(pieces) - pieces
        j = np.arange(len(beam)) - first[beam]
        v0 = v_in[beam] + j * piece_len[beam]
        p0 = origin[beam] + direction[beam] * v0[:, None]
        p1 = p0 + direction[beam] * piece_len[beam, None]
        i0, i1, j0, j1, rows = self._segment_footprints(p0, p1, radius)
        cost = self._row_counts(i0, i1, j0, j1, rows)
        per_beam = np.bincount(beam, weights=cost, minlength=n)
        beam_start = np.concatenate([[0], np.cumsum(pieces)])
        per_chunk = max(1, OWNER_TABLE // self.n_rays)
        owner = np.empty(per_chunk * self.n_rays, np.int64)  # reused: its pages stay mapped
        for chunk in _chunks(per_beam, per_chunk):
            lo, hi = beam_start[chunk[0]], beam_start[chunk[-1] + 1]
            piece_ids = np.arange(lo, hi)
            piece_ids = piece_ids[rows[piece_ids] > 0]
            if len(piece_ids) == 0:
                continue
            ray, piece = self._expand(piece_ids, i0, i1, j0, rows)
            # Duplicates (a ray seen by several pieces of one beam) are merged through a
            # (beams of the chunk × rays) table that is never cleared or scanned: every
            # candidate writes its index to its cell, and the one whose index stays there is
            # kept. O(candidates), no sort.
            cell = (beam[piece] - chunk[0]) * self.n_rays + ray
            order = np.arange(len(cell))
            owner[cell] = order
            keep = owner[cell] == order
            yield ray[keep], beam[piece[keep]]


def _chunks(cost: np.ndarray, max_items: int | None = None) -> Iterator[np.ndarray]:
    """Runs of primitives with nonzero candidate counts, cut where the running count
    crosses a multiple of the chunk size (a chunk holds at most one chunk's worth plus its
    last primitive), and so that no run spans more than `max_items` primitive indices."""
    live = np.flatnonzero(cost > 0)
    if len(live) == 0:
        return
    c = cost[live]
    chunk_of = ((np.cumsum(c) - c) // CANDIDATES_PER_CHUNK).astype(np.int64)
    cuts = np.flatnonzero(np.diff(chunk_of)) + 1
    for run in np.split(live, cuts):
        if max_items is None:
            yield run
            continue
        span_of = (run - run[0]) // max_items
        yield from np.split(run, np.flatnonzero(np.diff(span_of)) + 1)


def _all_pairs(n_rays: int, n: int) -> Iterator[tuple[np.ndarray, np.ndarray]]:
    """Every (ray, primitive) pair, in chunks (the fallback without a usable grid)."""
    per = max(1, CANDIDATES_PER_CHUNK // max(n_rays, 1))
    for s in range(0, n, per):
        prims = np.arange(s, min(n, s + per))
        yield (np.tile(np.arange(n_rays), len(prims)), np.repeat(prims, n_rays))


def segment_pairs(ray_origin: np.ndarray, ray_direction: np.ndarray, ray_length: np.ndarray,
                  origin: np.ndarray, direction: np.ndarray, length: np.ndarray,
                  radius: float) -> Iterator[tuple[np.ndarray, np.ndarray]]:
    """Chunks of candidate (ray, beam) pairs, each pair once, for rays that share no eye:
    every ray segment ray_origin + t ray_direction, 0 ≤ t ≤ ray_length (R,) (inf: up to
    where it leaves the beams' bounds), that comes within `radius` of a beam segment
    origin + v direction, 0 ≤ v ≤ length (B,), is listed with it (module docstring)."""
    n_rays, n_beams = len(ray_origin), len(origin)
    if n_rays == 0 or n_beams == 0:
        return
    ends = origin + direction * length[:, None]
    lo = np.minimum(origin, ends).min(axis=0) - radius
    hi = np.maximum(origin, ends).max(axis=0) + radius
    ray_length = np.minimum(ray_length, _box_exit(ray_origin, ray_direction, lo, hi))
    total = float(np.sum(np.maximum(ray_length, 0.0)) + np.sum(length))
    piece = max(PIECE_RADII * radius, total / MAX_SEGMENT_PIECES)
    beam_of, beam_centres = _pieces(origin, direction, length, piece)
    ray_of, ray_centres = _pieces(ray_origin, ray_direction, ray_length, piece)
    if len(beam_of) == 0 or len(ray_of) == 0:
        return
    beam_tree = cKDTree(beam_centres)
    reach = piece + radius
    # Chunks hold whole rays (pieces are in ray order), so no pair repeats across chunks.
    cuts = np.searchsorted(ray_of, ray_of[::QUERY_PIECES])
    for s, e in zip(cuts, [*cuts[1:], len(ray_of)], strict=True):
        if e <= s:
            continue
        chunk = cKDTree(ray_centres[s:e])
        near = chunk.sparse_distance_matrix(beam_tree, reach, output_type="ndarray")
        if len(near) == 0:
            continue
        key = np.unique(ray_of[s + near["i"]] * n_beams + beam_of[near["j"]])
        yield key // n_beams, key % n_beams


def _pieces(origin: np.ndarray, direction: np.ndarray, length: np.ndarray,
            piece: float) -> tuple[np.ndarray, np.ndarray]:
    """Segments cut into equal pieces no longer than `piece`: each piece's segment index and
    centre (segments of length ≤ 0 have none)."""
    count = np.where(length > 0, np.ceil(np.maximum(length, 0.0) / piece), 0).astype(np.int64)
    owner = np.repeat(np.arange(len(origin)), count)
    first = np.cumsum(count) - count
    j = np.arange(len(owner)) - first[owner]
    step = length[owner] / count[owner]
    centre = origin[owner] + direction[owner] * ((j + 0.5) * step)[:, None]
    return owner, centre


def _box_exit(origin: np.ndarray, direction: np.ndarray, lo: np.ndarray,
              hi: np.ndarray) -> np.ndarray:
    """Distance (N,) along each ray to where it leaves the box [lo, hi] (≤ 0 when it never
    meets the box ahead of its origin)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = (lo - origin) / direction
        t2 = (hi - origin) / direction
    inside = (origin >= lo) & (origin <= hi)
    far = np.where(np.isnan(t1), np.where(inside, np.inf, -np.inf), np.maximum(t1, t2))
    near = np.where(np.isnan(t1), np.where(inside, -np.inf, np.inf), np.minimum(t1, t2))
    t_out = far.min(axis=1)
    return np.where(near.max(axis=1) <= t_out, t_out, 0.0)
