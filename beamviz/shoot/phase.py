"""Henyey–Greenstein phase function: evaluation (stable near the forward peak) and sampling.

Convention (docs/theory.md §1): f is normalised over the sphere, its argument is cos θ = ω_in·ω_out
with both directions pointing the way light travels, and g > 0 scatters forward.
"""

from __future__ import annotations

import numpy as np

from beamviz.numerics import ISOTROPIC_G

INV_4PI = 1.0 / (4.0 * np.pi)


def one_minus_cos(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """1 - a·b for unit vectors (..., 3), accurate when a ≈ b: |a×b|²/(1 + a·b)
    (docs/theory.md §6)."""
    cos = np.sum(a * b, axis=-1)
    cross2 = np.sum(np.cross(a, b) ** 2, axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        near = cross2 / (1.0 + cos)
    return np.where(cos > 0, near, 1.0 - cos)


def hg_eval(one_minus_cos_theta: np.ndarray, g: np.ndarray | float) -> np.ndarray:
    """f(θ) = (1 - g²) / (4π ((1-g)² + 2g(1-cos θ))^1.5), given 1 - cos θ."""
    g = np.asarray(g, float)
    denom = (1.0 - g) ** 2 + 2.0 * g * one_minus_cos_theta
    with np.errstate(divide="ignore", invalid="ignore"):
        value = (1.0 - g * g) * INV_4PI / np.power(np.maximum(denom, 0.0), 1.5)
    value = np.where(denom > 0, value, 0.0)
    return np.where(np.abs(g) < ISOTROPIC_G, INV_4PI, value)


def hg_sample_cos(g: np.ndarray, u: np.ndarray) -> np.ndarray:
    """cos θ distributed ∝ HG(g), from uniform u in [0, 1)."""
    g = np.asarray(g, float)
    iso = np.abs(g) < ISOTROPIC_G
    gs = np.where(iso, 0.5, g)  # any value: replaced below, keeps the division finite
    s = (1.0 - gs * gs) / (1.0 - gs + 2.0 * gs * u)
    cos = (1.0 + gs * gs - s * s) / (2.0 * gs)
    return np.clip(np.where(iso, 1.0 - 2.0 * u, cos), -1.0, 1.0)


def orthonormal_basis(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors (N, 3) completing unit vectors n (N, 3) to a right-handed frame
    (Duff et al. 2017, branchless)."""
    sign = np.where(n[:, 2] >= 0, 1.0, -1.0)
    a = -1.0 / (sign + n[:, 2])
    b = n[:, 0] * n[:, 1] * a
    t = np.stack([1.0 + sign * n[:, 0] ** 2 * a, sign * b, -sign * n[:, 0]], axis=1)
    s = np.stack([b, sign + n[:, 1] ** 2 * a, -n[:, 1]], axis=1)
    return t, s


def around(axis: np.ndarray, cos: np.ndarray, phi: np.ndarray) -> np.ndarray:
    """Unit directions (N, 3) at polar cosine `cos` and azimuth `phi` about unit `axis`."""
    sin = np.sqrt(np.maximum(0.0, 1.0 - cos * cos))
    t, s = orthonormal_basis(axis)
    return (t * (sin * np.cos(phi))[:, None] + s * (sin * np.sin(phi))[:, None]
            + axis * cos[:, None])


def hg_sample(wi: np.ndarray, g: np.ndarray, u1: np.ndarray, u2: np.ndarray) -> np.ndarray:
    """New travel directions (N, 3) scattered from travel directions wi (N, 3) by HG(g)."""
    return around(wi, hg_sample_cos(g, u1), 2.0 * np.pi * u2)
