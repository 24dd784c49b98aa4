"""Emission: where each light path starts, which way it goes and what power it carries.

Lights are chosen with probability ∝ their flux (mean over channels) and each path carries
Φ_light / (p_light · N), so a pass's emitted power sums to the scene's total flux on average.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from beamviz.scene.prepare import LightTable
from beamviz.shoot import kernels
from beamviz.shoot.rng import SplitDraws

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


def sample_emission(lights: LightTable, rng: np.random.Generator, n: int, *,
                    run=None, ranges: list[tuple[int, int]] | None = None) -> Emission:
    """Sample n light path starts (all three light kinds; the per-path work is
    `kernels.emit`). `run(fn, ranges)`, when given, calls fn on each (lo, hi) range of the
    paths (a thread pool's map, say), `ranges` (default: RANGE paths each), and each range
    draws its own random numbers (`SplitDraws` over `rng`); the starts do not depend on
    them."""
    prob = light_probabilities(lights)
    if n == 0 or prob.sum() == 0:
        z = np.zeros((0, 3))
        return Emission(z, z, z, np.zeros(0, np.int64), np.zeros(0, np.int64))
    # The light choice of rng.choice(count, n, p=prob), whose numbers are the first draw:
    # the first light whose cumulative probability exceeds a uniform number.
    cdf = prob.cumsum()
    cdf /= cdf[-1]
    choice_u, u = np.empty(n), np.empty((n, 3))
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

    def fill(job):  # each range's numbers of the two draws, drawn by its thread
        (lo, hi), (choice_gen, start_gen) = job
        choice_gen.random(out=choice_u[lo:hi])
        start_gen.random(out=u[lo:hi])
        kernels.emit(lo, hi, choice_u, u, *table, which, origin, direction, power, medium)

    if ranges is None:
        ranges = [(lo, min(lo + RANGE, n)) for lo in range(0, n, RANGE)]
    streams = SplitDraws(rng)
    jobs = list(zip(ranges, streams.split(ranges, 1, 3), strict=True))
    if run is None:
        for job in jobs:
            fill(job)
    else:
        run(fill, jobs)
    streams.done(ranges, 1, 3)
    return Emission(origin, direction, power, medium, which)
