"""Photon-beam data with a 2D (disc) kernel: Point×Beam 2D (pb2d, docs/theory.md §2.5) and the
two Beam×Beam 2D estimators (§2.7 and §2.8), named by geometry because which one the paper
calls 2D₁ and which 2D₂ is unconfirmed (docs/theory.md §10):

bb2d-query (§2.7, kernel ⟂ the camera ray, integrated along the photon beam):
    L ≈ Σ_b Φ_b σs f ∫_{v-}^{v+} K2(d_c(v)) Tr_c(t_c(v)) Tr_b(v) dv,  t_c(v) = a + v cos,
    d_c(v)² = u² + sin²θ (v - v_b)², v-range |v - v_b| < H clipped to [0, ℓ_b] and to
    t_c(v) ∈ [0, end_t].
bb2d-beam (§2.8, kernel ⟂ the photon beam, integrated along the camera ray):
    L ≈ Σ_b Φ_b σs f ∫_{t-}^{t+} K2(d_b(t)) Tr_c(t) Tr_b(v_b(t)) dt,  v_b(t) = t cos - β,
    d_b(t)² = u² + sin²θ (t - t_b)², t-range |t - t_b| < H, v_b(t) ∈ [0, ℓ_b], [0, end_t].
Both are closed form: on each camera-ray medium interval the optical depth Tr_c Tr_b is
linear in the integration variable, with slope κ = σt,c cos + σt,b (query) or
σt,c + σt,b cos (beam); in one medium both are κ = σt(1 + ω_b·ω_c) (docs/theory.md §2.7). κ → 0
when the beam heads straight at the camera, and κ < 0 can happen across media, so the
integral is `exp_poly_integral` (series for small |κL|, always from the end where the
exponential is largest). The box kernel is constant along the range; Epanechnikov is a
quadratic in the integration variable, so both kernels are exact. As in bb1d, σs and g are
the beam's medium's and the camera range crosses every medium up to end_t.

pb2d: at a query point x, (σs L_i)(x) ≈ σs(x) Σ_b K2(d_x) Tr_b(v_x) f Φ_b for
    0 ≤ v_x ≤ ℓ_b (a disc ⟂ the beam); the camera integral is ray marching as in pp3d.
"""

from __future__ import annotations

import numpy as np

from beamviz.beams import BeamBatch
from beamviz.estimators.beams3d import all_pairs
from beamviz.estimators.common import (
    CameraLeg,
    accumulate,
    epanechnikov_coefficients,
    exp_poly_integral,
    kernel_2d,
    kernel_norm,
    march_samples,
    phase_to_camera,
)
from beamviz.estimators.pairs import BeamPairs, linear_range
from beamviz.estimators.points import STEP_FRACTION
from beamviz.scene.prepare import MediaTable
from beamviz.shoot.media import exp_neg


def pb2d(eye: np.ndarray, directions: np.ndarray, leg: CameraLeg, beams: BeamBatch,
         media: MediaTable, radius: float, kernel: str, offsets: np.ndarray) -> np.ndarray:
    """Point×Beam 2D medium radiance (R, 3) by stratified ray marching."""
    out = np.zeros((len(directions), 3))
    if len(beams) == 0:
        return out
    step = STEP_FRACTION * radius
    length, medium = beams["length"], beams["medium"]
    for p in all_pairs(eye, directions, beams, radius):
        lo, hi = p.camera_range(length[p.beam], 0.0, 0.0, leg.scatter_end[p.ray])
        idx, t = march_samples(lo, hi, offsets[p.ray], step)
        ray = p.ray[idx]
        k = leg.locate(ray, t)
        beam = p.beam[idx]
        v_x = t * p.cos[idx] - p.beta[idx]
        ok = leg.in_scattering(ray, t, k) & (v_x >= 0.0) & (v_x <= length[beam])
        idx, t, ray, k, beam, v_x = (x[ok] for x in (idx, t, ray, k, beam, v_x))
        d2 = p.axis_distance2(idx, t)
        q_med = leg.medium[ray, k]
        f = phase_to_camera(p.cos[idx], p.sin2[idx], media.g[q_med])
        w = step * kernel_2d(d2, radius, kernel) * f
        tau = leg.depth(ray, t, k) + v_x[:, None] * media.sigma_t[medium[beam]]
        contrib = w[:, None] * media.sigma_s[q_med] * beams["power"][beam] * exp_neg(tau)
        accumulate(out, ray, contrib)
    return out


def _profile_coefficients(p: BeamPairs, sel: np.ndarray, offset: np.ndarray, radius: float,
                          kernel: str):
    if kernel == "box":
        return (np.ones(len(sel)),)
    par = p.parallel[sel]
    return epanechnikov_coefficients(offset, p.u2[sel], np.where(par, 0.0, p.sin2[sel]),
                                     radius)


def _finish(out, p: BeamPairs, beams: BeamBatch, media: MediaTable, total, norm) -> None:
    medium = beams["medium"][p.beam]
    f = phase_to_camera(p.cos, p.sin2, media.g[medium])
    flux = beams["power"][p.beam] * media.sigma_s[medium]
    accumulate(out, p.ray, (norm * f)[:, None] * flux * total)


def bb2d_beam(eye: np.ndarray, directions: np.ndarray, leg: CameraLeg, beams: BeamBatch,
              media: MediaTable, radius: float, kernel: str) -> np.ndarray:
    """Beam×Beam 2D, kernel ⟂ the photon beam, integrated along the camera ray (R, 3)."""
    out = np.zeros((len(directions), 3))
    if len(beams) == 0:
        return out
    norm = kernel_norm(2, radius, kernel)
    length, sigma_b = beams["length"], media.sigma_t[beams["medium"]]
    for p in all_pairs(eye, directions, beams, radius):
        lo, hi = p.camera_range(length[p.beam], 0.0, 0.0, leg.end_t[p.ray])
        total = np.zeros((len(p.ray), 3))
        for k in range(leg.intervals):
            start = leg.bounds[p.ray, k]
            a = np.maximum(lo, start)
            b = np.minimum(hi, leg.bounds[p.ray, k + 1])
            sel = np.flatnonzero(b > a)
            if len(sel) == 0:
                continue
            ray, beam, a, b = p.ray[sel], p.beam[sel], a[sel], b[sel]
            sig_c, sig_b = leg.sigma_t[ray, k], sigma_b[beam]
            v_a = np.maximum(a * p.cos[sel] - p.beta[sel], 0.0)
            tau_a = leg.tau0[ray, k] + (a - start[sel])[:, None] * sig_c + v_a[:, None] * sig_b
            kappa = sig_c + p.cos[sel, None] * sig_b
            coef = _profile_coefficients(p, sel, a - p.t_b[sel], radius, kernel)
            total[sel] += exp_poly_integral(tau_a, kappa, b - a, *coef)
        _finish(out, p, beams, media, total, norm)
    return out


def bb2d_query(eye: np.ndarray, directions: np.ndarray, leg: CameraLeg, beams: BeamBatch,
               media: MediaTable, radius: float, kernel: str) -> np.ndarray:
    """Beam×Beam 2D, kernel ⟂ the camera ray, integrated along the photon beam (R, 3)."""
    out = np.zeros((len(directions), 3))
    if len(beams) == 0:
        return out
    norm = kernel_norm(2, radius, kernel)
    length, sigma_b = beams["length"], media.sigma_t[beams["medium"]]
    for p in all_pairs(eye, directions, beams, radius):
        lo, hi = p.beam_range(length[p.beam])
        total = np.zeros((len(p.ray), 3))
        for k in range(leg.intervals):
            # The beam's v-range whose camera projection t_c(v) = a + v cos is in interval k.
            start = leg.bounds[p.ray, k]
            end = np.minimum(leg.bounds[p.ray, k + 1], leg.end_t[p.ray])
            r_lo, r_hi = linear_range(-p.a, p.cos, np.maximum(start, 0.0), end)
            a = np.maximum(lo, r_lo)
            b = np.minimum(hi, r_hi)
            sel = np.flatnonzero((b > a) & (end > start))
            if len(sel) == 0:
                continue
            ray, beam, a, b = p.ray[sel], p.beam[sel], a[sel], b[sel]
            sig_c, sig_b = leg.sigma_t[ray, k], sigma_b[beam]
            t_a = np.clip(p.a[sel] + a * p.cos[sel], start[sel], end[sel])
            tau_a = leg.tau0[ray, k] + (t_a - start[sel])[:, None] * sig_c + a[:, None] * sig_b
            kappa = p.cos[sel, None] * sig_c + sig_b
            coef = _profile_coefficients(p, sel, a - p.v_b[sel], radius, kernel)
            total[sel] += exp_poly_integral(tau_a, kappa, b - a, *coef)
        _finish(out, p, beams, media, total, norm)
    return out
