"""Independent reference values: closed forms and 1D quadrature (no beamviz estimator code).

`single_scattering_point_light` integrates, for each camera ray x(t) = eye + t ω,
    L = ∫_0^s σs f(cos θ(t)) I e^{-σt d(t)} / d(t)² e^{-σt t} dt,   d(t) = |x(t) - x_light|,
with cos θ = ω_in·ω_out, ω_in = (x - x_light)/d and ω_out = -ω (towards the eye), by
Gauss–Legendre quadrature split at the ray's closest approach to the light.
"""

from __future__ import annotations

import numpy as np


def hg(cos: np.ndarray, g: float) -> np.ndarray:
    """Textbook Henyey–Greenstein, normalised over the sphere."""
    return (1 - g * g) / (4 * np.pi * (1 + g * g - 2 * g * cos) ** 1.5)


def ray_box_exit(eye: np.ndarray, dirs: np.ndarray, lo, hi) -> np.ndarray:
    """Distance (N,) from an eye inside the box to where each ray leaves it."""
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = (np.asarray(lo) - eye) / dirs
        t2 = (np.asarray(hi) - eye) / dirs
    far = np.where(np.isnan(t1), np.inf, np.maximum(t1, t2))
    return np.min(far, axis=1)


def single_scattering_point_light(eye, dirs, t_end, light_pos, intensity, sigma_s, sigma_t,
                                  g, nodes: int = 600) -> np.ndarray:
    """Medium radiance (N, 3) of single scattering from an isotropic point light."""
    x, w = np.polynomial.legendre.leggauss(nodes)
    out = np.zeros((len(dirs), 3))
    for k, (d, s) in enumerate(zip(dirs, t_end, strict=True)):
        t_close = np.clip(np.dot(np.asarray(light_pos) - eye, d), 0.0, s)
        total = np.zeros(3)
        for a, b in ((0.0, t_close), (t_close, s)):
            if b <= a:
                continue
            t = 0.5 * (b - a) * x + 0.5 * (b + a)
            p = eye + t[:, None] * d
            to_p = p - light_pos
            dist = np.linalg.norm(to_p, axis=1)
            cos = (to_p / dist[:, None]) @ (-d)
            f = hg(cos, g)
            tr = np.exp(-np.outer(dist + t, sigma_t))
            integrand = (sigma_s[None, :] * intensity[None, :] * (f / dist**2)[:, None] * tr)
            total += 0.5 * (b - a) * (w @ integrand)
        out[k] = total
    return out
