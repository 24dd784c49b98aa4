"""Density grids: procedural noise, and trilinear lookup that matches GL_LINEAR sampling of a
3D texture with CLAMP_TO_EDGE (voxel values sit at voxel centres), so the CPU reference and
the GPU read the same field."""

from __future__ import annotations

import numpy as np

from beamviz.scene.model import NoiseDensity


def noise_grid(spec: NoiseDensity) -> np.ndarray:
    """Fractal value noise (nx, ny, nz) float32 in [0, 1], thresholded (see NoiseDensity)."""
    rng = np.random.default_rng(spec.seed)
    axes = [np.linspace(0.0, 1.0, n) for n in spec.resolution]
    x, y, z = np.meshgrid(*axes, indexing="ij")
    total = np.zeros(spec.resolution)
    norm = 0.0
    for octave in range(spec.octaves):
        cells = int(np.ceil(spec.frequency * 2**octave)) + 1
        lattice = rng.random((cells + 1,) * 3)
        scale = cells - 1
        total += 0.5**octave * _lattice_lookup(lattice, x * scale, y * scale, z * scale)
        norm += 0.5**octave
    value = total / norm
    return np.clip((value - spec.threshold) / (1.0 - spec.threshold), 0.0, None).astype(
        np.float32)


def _lattice_lookup(lattice: np.ndarray, x, y, z) -> np.ndarray:
    """Smooth (smoothstep-weighted) trilinear interpolation of lattice values at x, y, z."""
    i, j, k = (np.minimum(np.floor(c).astype(int), lattice.shape[0] - 2) for c in (x, y, z))
    fx, fy, fz = (c - f for c, f in ((x, i), (y, j), (z, k)))
    fx, fy, fz = (f * f * (3 - 2 * f) for f in (fx, fy, fz))
    out = 0.0
    for di in (0, 1):
        wx = fx if di else 1 - fx
        for dj in (0, 1):
            wy = fy if dj else 1 - fy
            for dk in (0, 1):
                wz = fz if dk else 1 - fz
                out = out + wx * wy * wz * lattice[i + di, j + dj, k + dk]
    return out


def trilinear(grid: np.ndarray, box_min: np.ndarray, box_max: np.ndarray,
              points: np.ndarray) -> np.ndarray:
    """Density (N,) at world points (N, 3); 0 outside the box.

    Texel centres are at (i + 0.5)/n of the box; between the outer centres and the box faces
    the value is clamped to the edge voxel, as GL_LINEAR with CLAMP_TO_EDGE does.
    """
    n = np.array(grid.shape)
    u = (points - box_min) / (box_max - box_min)
    inside = np.all((u >= 0.0) & (u <= 1.0), axis=1)
    c = np.clip(u * n - 0.5, 0.0, n - 1)
    i0 = np.minimum(np.floor(c).astype(np.int64), n - 1)
    i1 = np.minimum(i0 + 1, n - 1)
    f = c - i0
    out = np.zeros(len(points))
    for corner in range(8):
        pick = [(corner >> a) & 1 for a in range(3)]
        idx = tuple(np.where(pick[a], i1[:, a], i0[:, a]) for a in range(3))
        w = np.prod([np.where(pick[a], f[:, a], 1.0 - f[:, a]) for a in range(3)], axis=0)
        out += w * grid[idx]
    return np.where(inside, out, 0.0)
