"""Photon-point data estimators: Point×Point 3D (pp3d), Beam×Point 2D (bp2d, the beam
radiance estimate) and Beam×Point 3D (bp3d), docs/theory.md §2.1–§2.3.

Points carry power with the collision weight σs/σt folded in (`PointBatch`), so these
estimators take no explicit σs (docs/theory.md §1). Their camera-side integral is restricted to
the walk's scattering intervals before end_t (σs = 0 elsewhere, so the true integrand
vanishes there), and it is attenuated by the walk's optical depth through every medium.

pp3d: L ≈ Σ_k Δ Tr_c(t_k) Σ_i K3(|x_{t_k} - x_i|) f(ω_i, -ω_c) Φ_i
    t_k = (k + ξ_ray) Δ, stratified ray marching: one offset ξ per ray per pass drawn from
    the pass's estimator stream, step Δ = STEP_FRACTION · r. Averaged over ξ this is
    exactly bp3d (E_ξ Σ_k Δ g(t_k) = ∫ g dt), so marching adds noise, not bias; Δ ≤ r/2
    puts ≥ 2 samples on an average chord (4r/3) so the added noise stays small next to the
    photon noise. Distance sampling would add noise ∝ the whole ray's optical depth on
    every ray, and marching only samples inside the chords of the points, so it is the
    cheaper of the two at equal noise.
bp2d: L ≈ Σ_{i: d_i < r} K2(d_i) Tr_c(t_i) f(ω_i, -ω_c) Φ_i (disc ⟂ the ray, t exact).
bp3d: L ≈ Σ_i f Φ_i ∫_{t_i - h}^{t_i + h} K3 Tr_c(t) dt, chord through the ball,
    integrated exactly per medium interval: box K3 gives K3 e^{-τ(A)} L φ0(σt L) with
    φ0(x) = -expm1(-x)/x (docs/theory.md §6); the Epanechnikov profile is a quadratic in t, done
    with `exp_poly_integral`.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from beamviz.beams import PointBatch
from beamviz.estimators.common import (
    CameraLeg,
    accumulate,
    epanechnikov_coefficients,
    exp_poly_integral,
    kernel_2d,
    kernel_3d,
    kernel_norm,
    march_samples,
    phase_to_camera,
)
from beamviz.estimators.pairs import PointPairs, point_pairs
from beamviz.estimators.spatial import RayBins
from beamviz.scene.prepare import MediaTable
from beamviz.shoot.media import exp_neg

STEP_FRACTION = 0.5  # ray-marching step Δ as a fraction of the pass radius


def _pairs(eye: np.ndarray, directions: np.ndarray, points: PointBatch,
           radius: float) -> Iterator[PointPairs]:
    """The pass's (ray, photon) pairs whose ball meets the ray (`pairs.point_pairs`)."""
    bins = RayBins(eye, directions)
    return point_pairs(bins, directions, points["position"], points["direction"], radius)


def _weight(p: PointPairs, points: PointBatch, media: MediaTable) -> np.ndarray:
    """f(ω_i, -ω_c) Φ_i per pair: (P, 3)."""
    g = media.g[points["medium"][p.point]]
    f = phase_to_camera(p.cos, np.maximum(1.0 - p.cos * p.cos, 0.0), g)
    return f[:, None] * points["power"][p.point]


def pp3d(eye: np.ndarray, directions: np.ndarray, leg: CameraLeg, points: PointBatch,
         media: MediaTable, radius: float, kernel: str, offsets: np.ndarray) -> np.ndarray:
    """Point×Point 3D medium radiance (R, 3) by stratified ray marching.

    offsets : (R,) ξ in [0, 1), this pass's marching offset of each ray.
    """
    out = np.zeros((len(directions), 3))
    if len(points) == 0:
        return out
    step = STEP_FRACTION * radius
    for p in _pairs(eye, directions, points, radius):
        h = np.sqrt(radius * radius - p.d2)
        lo = np.maximum(p.t - h, 0.0)
        hi = np.minimum(p.t + h, leg.scatter_end[p.ray])
        idx, t = march_samples(lo, hi, offsets[p.ray], step)
        ray = p.ray[idx]
        k = leg.locate(ray, t)
        ok = leg.in_scattering(ray, t, k)
        idx, t, ray, k = idx[ok], t[ok], ray[ok], k[ok]
        d2 = p.d2[idx] + (t - p.t[idx]) ** 2
        w = step * kernel_3d(d2, radius, kernel)
        contrib = (w[:, None] * exp_neg(leg.depth(ray, t, k))) * _weight(p, points, media)[idx]
        accumulate(out, ray, contrib)
    return out


def bp2d(eye: np.ndarray, directions: np.ndarray, leg: CameraLeg, points: PointBatch,
         media: MediaTable, radius: float, kernel: str) -> np.ndarray:
    """Beam×Point 2D (BRE) medium radiance (R, 3)."""
    out = np.zeros((len(directions), 3))
    if len(points) == 0:
        return out
    for p in _pairs(eye, directions, points, radius):
        k = leg.locate(p.ray, p.t)
        ok = leg.in_scattering(p.ray, p.t, k)
        w = np.where(ok, kernel_2d(p.d2, radius, kernel), 0.0)
        tr = exp_neg(leg.depth(p.ray, np.maximum(p.t, 0.0), k))
        accumulate(out, p.ray, (w[:, None] * tr) * _weight(p, points, media))
    return out


def bp3d(eye: np.ndarray, directions: np.ndarray, leg: CameraLeg, points: PointBatch,
         media: MediaTable, radius: float, kernel: str) -> np.ndarray:
    """Beam×Point 3D medium radiance (R, 3): exact chord integral per medium interval."""
    out = np.zeros((len(directions), 3))
    if len(points) == 0:
        return out
    norm = kernel_norm(3, radius, kernel)
    for p in _pairs(eye, directions, points, radius):
        h = np.sqrt(radius * radius - p.d2)
        lo, hi = p.t - h, p.t + h
        total = np.zeros((len(p.ray), 3))
        for k in range(leg.intervals):
            start = leg.bounds[p.ray, k]
            a = np.maximum(lo, np.maximum(start, 0.0))
            b = np.minimum.reduce([hi, leg.bounds[p.ray, k + 1], leg.end_t[p.ray]])
            ok = leg.scatters[p.ray, k] & (b > a)
            if not ok.any():
                continue
            sel = np.flatnonzero(ok)
            ray, a, b = p.ray[sel], a[sel], b[sel]
            sigma = leg.sigma_t[ray, k]
            tau_a = leg.tau0[ray, k] + (a - start[sel])[:, None] * sigma
            if kernel == "box":
                coef = (np.ones(len(sel)),)
            else:
                coef = epanechnikov_coefficients(a - p.t[sel], p.d2[sel], 1.0, radius)
            total[sel] += exp_poly_integral(tau_a, sigma, b - a, *coef)
        accumulate(out, p.ray, norm * total * _weight(p, points, media))
    return out
