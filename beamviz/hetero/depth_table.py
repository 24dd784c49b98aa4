"""Optical depth of the grid media tabulated along rays: the CPU reference's per-pixel
ray-marched table and, at low resolution, the GPU's progressive deep shadow map.

A table holds, for each ray, τ at S + 1 evenly spaced distances from 0 to the ray's `far`
(where it leaves the grid media, or meets a surface); τ between samples is interpolated
linearly, the ray-marching analogue of "interpolate τ, never Tr" (docs/theory.md §5.2).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from beamviz.scene.prepare import MediaTable
from beamviz.shoot.tracking import grid_exit, grid_sigma_t, march_step


@dataclass(frozen=True)
class DepthTable:
    far: np.ndarray  # (N,) distance of the last sample, m
    tau: np.ndarray  # (N, S + 1) optical depth at j·far/S

    @property
    def samples(self) -> int:
        return self.tau.shape[1] - 1

    def at(self, ray: np.ndarray, t: np.ndarray) -> np.ndarray:
        """τ (P,) at distances t (P,) along rays `ray` (P,); constant beyond `far`."""
        far = self.far[ray]
        with np.errstate(divide="ignore", invalid="ignore"):
            x = np.where(far > 0, np.clip(t / far, 0.0, 1.0) * self.samples, 0.0)
        j = np.minimum(np.floor(x).astype(np.int64), self.samples - 1)
        f = x - j
        return (1.0 - f) * self.tau[ray, j] + f * self.tau[ray, j + 1]


def map_samples(media: MediaTable, far: float, slices: int, shrink: float) -> int:
    """Samples of a deep shadow map whose rays reach `far`: `slices`, grown by 1/shrink (the
    radius ratio r_i/r_1), but none closer together than the grids' march step. Counted, not
    derived from a spacing, so that far distances a rounding apart give the same count."""
    n_slices = int(max(1, np.ceil(slices / max(shrink, 1e-9))))
    if not far > 0:
        return 1
    return max(1, min(n_slices, int(np.ceil(far / march_step(media)))))


def march_table(media: MediaTable, origins: np.ndarray, directions: np.ndarray,
                end_t: np.ndarray, *, offset: float, step: float | None = None,
                samples: int | None = None, far: np.ndarray | None = None) -> DepthTable:
    """Tabulate τ along rays by the midpoint rule with `samples` samples (or as many as
    keep them about `step` apart), shifted by `offset` (in [0, 1) of a sample spacing;
    random per pass for an unbiased average).

    far : common sample range per ray; default: where the ray leaves the grid media, but
    not past its surface (`end_t`).
    """
    if far is None:
        far = np.minimum(grid_exit(media, origins, directions), end_t)
    far = np.maximum(far, 0.0)
    if samples is None:
        samples = max(1, int(np.ceil(float(far.max(initial=0.0)) / step)))
    h = far / samples
    tau = np.zeros((len(origins), samples + 1))
    for j in range(samples):
        t = (j + offset) * h
        points = origins + directions * t[:, None]
        tau[:, j + 1] = tau[:, j] + h * grid_sigma_t(media, points)
    return DepthTable(far, tau)
