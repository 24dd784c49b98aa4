"""Photon-beam data with a 3D (ball) kernel: Point×Beam 3D (pb3d, docs/theory.md §2.4) and
Beam×Beam 3D (bb3d, §2.6).

Beams carry uncollided flux (`BeamBatch`), so both take σs explicitly and Tr_b(v) =
exp(-σt v) in the beam's own medium (a beam lies in one medium).

pb3d: at a query point x on the camera ray,
    (σs L_i)(x) ≈ σs(x) Σ_b Φ_b f(ω_b, -ω_c) ∫_{v-}^{v+} K3(|x - x_b - v ω_b|) Tr_b(v) dv
    with [v-, v+] the beam's chord in the ball B(x, r) clipped to [0, ℓ_b]; box K3 gives
    K3 e^{-σt v-} L φ0(σt L), Epanechnikov a quadratic profile (`exp_poly_integral`).
    The camera integral is stratified ray marching as in pp3d (step STEP_FRACTION·r, one
    offset per ray per pass, only in the walk's scattering intervals; σs and g are those
    of the query point's medium, docs/theory.md §2.4).
bb3d: L ≈ Σ_b Φ_b σs f ∫_t ∫_v K3 Tr_c(t) Tr_b(v) dv dt over the (t, v) ellipse, which
    has no elementary closed form: the inner v integral is the pb3d chord (exact), the
    outer t integral BB3D_NODES-point Gauss–Legendre quadrature over the ray's range inside
    the capsule. The inner chord length √(r² - d²(t)) has square-root ends at
    t_b ± H (H = √((r² - u²)/sin²θ)), so the nodes are placed in φ with
    t = t_b + H sin φ, where the integrand is smooth (cos²φ for an infinite beam: the
    8-point rule is exact to ~1e-7 there). Ranges much shorter than H (near-parallel pairs,
    short beams) use plain Gauss–Legendre in t. The camera range runs to end_t through
    every medium (like bb1d), and σs, g are the beam's medium's.
"""

from __future__ import annotations

import numpy as np

from beamviz.beams import BeamBatch
from beamviz.estimators.common import (
    CameraLeg,
    accumulate,
    epanechnikov_coefficients,
    exp_poly_integral,
    kernel_norm,
    march_samples,
    phase_to_camera,
)
from beamviz.estimators.pairs import beam_pairs
from beamviz.estimators.points import STEP_FRACTION
from beamviz.estimators.spatial import RayBins
from beamviz.scene.prepare import MediaTable
from beamviz.shoot.media import exp_neg

BB3D_NODES = 8  # Gauss–Legendre nodes of bb3d's outer (camera) integral
SUBSTITUTE_BELOW = 10.0  # use t = t_b + H sin φ when H < this × the range length
PAIRS_PER_SUBCHUNK = 1 << 16  # bb3d pairs evaluated at once (× nodes × 3 channels)


def all_pairs(eye: np.ndarray, directions: np.ndarray, beams: BeamBatch, radius: float):
    """The (ray, beam) pairs of a pass whose lines come within `radius`."""
    bins = RayBins(eye, directions)
    return beam_pairs(bins, directions, beams["origin"], beams["direction"], beams["length"],
                      radius)


def chord_integral(v_x: np.ndarray, d2: np.ndarray, length: np.ndarray, sigma: np.ndarray,
                   radius: float, kernel: str) -> np.ndarray:
    """∫ profile(√(d² + (v - v_x)²)) e^{-σ v} dv over the beam chord in the ball of radius
    r around a point at axial position v_x and squared axis distance d2, clipped to [0, ℓ];
    (P, 3), without the kernel's normalisation."""
    h = np.sqrt(np.maximum(radius * radius - d2, 0.0))
    v0 = np.clip(v_x - h, 0.0, length)
    v1 = np.clip(v_x + h, 0.0, length)
    ell = np.where(d2 < radius * radius, v1 - v0, 0.0)
    if kernel == "box":
        coef = (np.ones_like(ell),)
    else:
        coef = epanechnikov_coefficients(v0 - v_x, d2, 1.0, radius)
    return exp_poly_integral(v0[:, None] * sigma, sigma, ell, *coef)


def pb3d(eye: np.ndarray, directions: np.ndarray, leg: CameraLeg, beams: BeamBatch,
         media: MediaTable, radius: float, kernel: str, offsets: np.ndarray) -> np.ndarray:
    """Point×Beam 3D medium radiance (R, 3) by stratified ray marching."""
    out = np.zeros((len(directions), 3))
    if len(beams) == 0:
        return out
    step = STEP_FRACTION * radius
    norm = kernel_norm(3, radius, kernel)
    length, medium = beams["length"], beams["medium"]
    for p in all_pairs(eye, directions, beams, radius):
        lo, hi = p.camera_range(length[p.beam], -radius, radius, leg.scatter_end[p.ray])
        idx, t = march_samples(lo, hi, offsets[p.ray], step)
        ray = p.ray[idx]
        k = leg.locate(ray, t)
        ok = leg.in_scattering(ray, t, k)
        idx, t, ray, k = idx[ok], t[ok], ray[ok], k[ok]
        beam = p.beam[idx]
        d2 = p.axis_distance2(idx, t)
        v_x = t * p.cos[idx] - p.beta[idx]
        inner = chord_integral(v_x, d2, length[beam], media.sigma_t[medium[beam]], radius,
                               kernel)
        q_med = leg.medium[ray, k]  # the query point's medium: σs(x) and its phase
        f = phase_to_camera(p.cos[idx], p.sin2[idx], media.g[q_med])
        w = (step * norm) * f
        contrib = (w[:, None] * media.sigma_s[q_med] * beams["power"][beam] * inner
                   * exp_neg(leg.depth(ray, t, k)))
        accumulate(out, ray, contrib)
    return out


def bb3d(eye: np.ndarray, directions: np.ndarray, leg: CameraLeg, beams: BeamBatch,
         media: MediaTable, radius: float, kernel: str,
         nodes: int = BB3D_NODES) -> np.ndarray:
    """Beam×Beam 3D medium radiance (R, 3): exact inner chord, Gauss–Legendre outer."""
    out = np.zeros((len(directions), 3))
    if len(beams) == 0:
        return out
    x_q, w_q = np.polynomial.legendre.leggauss(nodes)
    norm = kernel_norm(3, radius, kernel)
    length, medium = beams["length"], beams["medium"]
    r2 = radius * radius
    for pairs in all_pairs(eye, directions, beams, radius):
        for s in range(0, len(pairs.ray), PAIRS_PER_SUBCHUNK):
            p = pairs.select(slice(s, s + PAIRS_PER_SUBCHUNK))
            lo, hi = p.camera_range(length[p.beam], -radius, radius, leg.end_t[p.ray])
            keep = hi > lo
            p, lo, hi = p.select(keep), lo[keep], hi[keep]
            n = len(p.ray)
            if n == 0:
                continue
            sub = ~p.parallel & (p.half < SUBSTITUTE_BELOW * (hi - lo))
            half = np.where(sub, p.half, 1.0)
            phi_lo = np.arcsin(np.clip((lo - p.t_b) / half, -1.0, 1.0))
            phi_hi = np.arcsin(np.clip((hi - p.t_b) / half, -1.0, 1.0))
            a = np.where(sub, phi_lo, lo)[:, None]
            b = np.where(sub, phi_hi, hi)[:, None]
            x = 0.5 * (a + b) + 0.5 * (b - a) * x_q[None, :]  # (n, Q): φ or t
            wt = 0.5 * (b - a) * w_q[None, :]
            sin_phi = np.sin(x)
            t = np.where(sub[:, None], p.t_b[:, None] + half[:, None] * sin_phi, x)
            jac = np.where(sub[:, None], half[:, None] * np.cos(x), 1.0)
            # d²(t): u² + (r² - u²) sin²φ exactly on the substituted nodes (no t_b - t).
            d2 = np.where(sub[:, None], p.u2[:, None] + (r2 - p.u2[:, None]) * sin_phi ** 2,
                          np.where(p.parallel[:, None], p.u2[:, None],
                                   p.u2[:, None] + p.sin2[:, None]
                                   * (x - p.t_b[:, None]) ** 2))
            t, d2, weight = t.ravel(), d2.ravel(), (wt * jac).ravel()
            pair = np.repeat(np.arange(n), nodes)
            beam, ray = p.beam[pair], p.ray[pair]
            v_x = t * p.cos[pair] - p.beta[pair]
            inner = chord_integral(v_x, d2, length[beam], media.sigma_t[medium[beam]],
                                   radius, kernel)
            tr_c = exp_neg(leg.depth(ray, np.clip(t, 0.0, None)))
            per_pair = np.zeros((n, 3))
            for ch in range(3):
                per_pair[:, ch] = np.bincount(pair, weights=weight * inner[:, ch] * tr_c[:, ch],
                                              minlength=n)
            g = media.g[medium[p.beam]]
            f = phase_to_camera(p.cos, p.sin2, g)
            flux = beams["power"][p.beam] * media.sigma_s[medium[p.beam]]
            accumulate(out, p.ray, (norm * f)[:, None] * flux * per_pair)
    return out
