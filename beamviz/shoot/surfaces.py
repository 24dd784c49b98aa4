"""Surface scattering for light paths: diffuse, mirror and smooth dielectric BSDF sampling.

Photon power is flux, so refraction does not rescale it by η² (that factor belongs to
radiance); with Fresnel-probability selection the dielectric weight is exactly 1.
"""

from __future__ import annotations

import numpy as np

from beamviz.shoot.phase import around


def facing(normal: np.ndarray, wi: np.ndarray) -> np.ndarray:
    """The normal (N, 3) turned to the side the travel direction wi (N, 3) arrives from."""
    sign = np.where(np.einsum("nc,nc->n", normal, wi) < 0, 1.0, -1.0)
    return normal * sign[:, None]


def sample_diffuse(n_facing: np.ndarray, u1: np.ndarray, u2: np.ndarray) -> np.ndarray:
    """Cosine-distributed directions about the facing normal (Malley's method)."""
    return around(n_facing, np.sqrt(u1), 2.0 * np.pi * u2)


def reflect(wi: np.ndarray, n: np.ndarray) -> np.ndarray:
    """Mirror reflection of travel directions wi about normals n."""
    return wi - 2.0 * np.einsum("nc,nc->n", wi, n)[:, None] * n


def fresnel_dielectric(cos_i: np.ndarray, eta: np.ndarray) -> np.ndarray:
    """Unpolarised Fresnel reflectance; cos_i > 0 on the incident side, eta = η_i/η_t."""
    sin2_t = eta * eta * np.maximum(0.0, 1.0 - cos_i * cos_i)
    tir = sin2_t >= 1.0
    cos_t = np.sqrt(np.maximum(0.0, 1.0 - sin2_t))
    with np.errstate(divide="ignore", invalid="ignore"):
        rs = (eta * cos_i - cos_t) / (eta * cos_i + cos_t)
        rp = (cos_i - eta * cos_t) / (cos_i + eta * cos_t)
    r = 0.5 * (rs * rs + rp * rp)
    return np.where(tir, 1.0, np.nan_to_num(r, nan=1.0))


def sample_dielectric(wi: np.ndarray, normal: np.ndarray, ior: np.ndarray,
                      u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Reflect with probability F, else refract. Returns (new directions, crossed mask).

    normal : (N, 3) geometric normal pointing outside; ior : (N,) inside over outside.
    """
    entering = np.einsum("nc,nc->n", wi, normal) < 0
    n_f = np.where(entering[:, None], normal, -normal)
    eta = np.where(entering, 1.0 / ior, ior)
    cos_i = -np.einsum("nc,nc->n", wi, n_f)
    f = fresnel_dielectric(cos_i, eta)
    refract = u >= f
    sin2_t = eta * eta * np.maximum(0.0, 1.0 - cos_i * cos_i)
    cos_t = np.sqrt(np.maximum(0.0, 1.0 - sin2_t))
    wt = eta[:, None] * wi + (eta * cos_i - cos_t)[:, None] * n_f
    wt /= np.linalg.norm(wt, axis=1, keepdims=True)
    out = np.where(refract[:, None], wt, reflect(wi, n_f))
    return out, refract
