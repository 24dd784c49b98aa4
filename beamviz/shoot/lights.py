"""Emission: where each light path starts, which way it goes and what power it carries.

Lights are chosen with probability ∝ their flux (mean over channels) and each path carries
Φ_light / (p_light · N), so a pass's emitted power sums to the scene's total flux on average.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from beamviz.scene.prepare import LIGHT_DIRECTIONAL, LIGHT_POINT, LIGHT_SPOT, LightTable
from beamviz.shoot.phase import around, orthonormal_basis


@dataclass(frozen=True)
class Emission:
    """N light path starts: origin (N, 3), direction (N, 3), power (N, 3) W, medium (N,)."""

    origin: np.ndarray
    direction: np.ndarray
    power: np.ndarray
    medium: np.ndarray


def light_probabilities(lights: LightTable) -> np.ndarray:
    flux = lights.power.mean(axis=1)
    total = flux.sum()
    return flux / total if total > 0 else np.zeros_like(flux)


def sample_emission(lights: LightTable, rng: np.random.Generator, n: int) -> Emission:
    """Sample n light path starts (all three light kinds, vectorised)."""
    prob = light_probabilities(lights)
    if n == 0 or prob.sum() == 0:
        z = np.zeros((0, 3))
        return Emission(z, z, z, np.zeros(0, np.int64))
    which = rng.choice(lights.count, size=n, p=prob)
    u = rng.random((n, 3))
    kind = lights.kind[which]
    origin = lights.position[which].copy()
    direction = np.empty((n, 3))

    point = kind == LIGHT_POINT
    direction[point] = around(np.tile([0.0, 0.0, 1.0], (point.sum(), 1)),
                              1.0 - 2.0 * u[point, 0], 2.0 * np.pi * u[point, 1])

    spot = kind == LIGHT_SPOT
    cos_max = lights.cos_max[which[spot]]
    cos = 1.0 - u[spot, 0] * (1.0 - cos_max)  # uniform in solid angle inside the cone
    direction[spot] = around(lights.direction[which[spot]], cos, 2.0 * np.pi * u[spot, 1])

    sun = kind == LIGHT_DIRECTIONAL
    axis = lights.direction[which[sun]]
    t, s = orthonormal_basis(axis)
    radius = lights.aperture_radius[which[sun]] * np.sqrt(u[sun, 0])
    phi = 2.0 * np.pi * u[sun, 1]
    origin[sun] += t * (radius * np.cos(phi))[:, None] + s * (radius * np.sin(phi))[:, None]
    direction[sun] = axis

    power = lights.power[which] / (prob[which][:, None] * n)
    return Emission(origin, direction, power, lights.medium[which].astype(np.int64))
