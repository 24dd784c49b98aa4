"""Emission: where each light path starts, which way it goes and what power it carries.

Lights are chosen with probability ∝ their flux (mean over channels) and each path carries
Φ_light / (p_light · N), so a pass's emitted power sums to the scene's total flux on average.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from beamviz.scene.prepare import LightTable
from beamviz.shoot import kernels

RANGE = 16384  # paths per call of the kernel, where the caller gives no ranges


@dataclass(frozen=True)
class Emission:
    """N light path starts: origin (N, 3), direction (N, 3), power (N, 3) W, medium (N,),
    and light (N,), the index of the light each path left."""

    origin: np.ndarray
    direction: np.ndarray
    power: np.ndarray
    medium: np.ndarray
    light: np.ndarray


def light_probabilities(lights: LightTable) -> np.ndarray:
    flux = lights.power.mean(axis=1)
    total = flux.sum()
    return flux / total if total > 0 else np.zeros_like(flux)


def sample_emission(lights: LightTable, key: int, n: int, *, run=None,
                    ranges: list[tuple[int, int]] | None = None) -> Emission:
    """Sample n light path starts (all three light kinds; the per-path work is
    `kernels.emit`), path i from its own counter-based stream,
    `rng.path_stream(key, i, rng.EMISSION_STEP)` (key: the pass's `rng.pass_key` for
    STREAM_PATHS, whose other steps are the paths'). `run(fn, ranges)`, when given,
    calls fn on each (lo, hi) range of the paths (a thread pool's map, say), `ranges`
    (default: RANGE paths each); the starts do not depend on them."""
    prob = light_probabilities(lights)
    if n == 0 or prob.sum() == 0:
        z = np.zeros((0, 3))
        return Emission(z, z, z, np.zeros(0, np.int64), np.zeros(0, np.int64))
    # The light choice: the first light whose cumulative probability exceeds a uniform
    # number.
    cdf = prob.cumsum()
    cdf /= cdf[-1]
    which = np.empty(n, np.int64)
    origin, direction, power = np.empty((n, 3)), np.empty((n, 3)), np.empty((n, 3))
    medium = np.empty(n, np.int64)
    table = (np.ascontiguousarray(lights.kind, np.int64),
             np.ascontiguousarray(lights.position, float),
             np.ascontiguousarray(lights.direction, float),
             np.ascontiguousarray(lights.cos_max, float),
             np.ascontiguousarray(lights.aperture_radius, float),
             np.ascontiguousarray(lights.power, float), prob, cdf,
             np.ascontiguousarray(lights.medium, np.int64))
    key = np.uint64(key)

    def fill(r):
        kernels.emit(r[0], r[1], key, *table, which, origin, direction, power, medium)

    if ranges is None:
        ranges = [(lo, min(lo + RANGE, n)) for lo in range(0, n, RANGE)]
    if run is None:
        for r in ranges:
            fill(r)
    else:
        run(fill, ranges)
    return Emission(origin, direction, power, medium, which)
