"""Beam×Beam 1D (the PPB estimator, theory.md §2.9) for a pinhole camera, float64, dense.

For camera ray x_c + t ω_c and beam x_b + v ω_b, with w0 = x_b - x_c, cos = ω_c·ω_b and
sin²θ = 1 - cos²:
    t_b = (w0·ω_c - (w0·ω_b) cos) / sin²θ     (closest point on the camera ray)
    v_b = ((w0·ω_c) cos - w0·ω_b) / sin²θ     (closest point on the beam)
    u   = |ω_c · (ω_b × w0)| / sinθ           (distance between the lines)
These are the §2.9 cross-product forms rewritten with (a×b)·(c×d) = (a·c)(b·d) - (a·d)(b·c),
so that every pixel-beam pair costs three dot products (matrix products over the chunk).
    L_m += K_r(u) σs f(ω_b, -ω_c) Φ_b Tr_c(t_b) Tr_b(v_b) / sinθ
for u < r, 0 < t_b < s (the first visible surface) and 0 < v_b < ℓ_b. Pairs with
sin²θ < PARALLEL_EPS are rejected (SmallUPBP/gvpm guard, theory.md §6).
"""

from __future__ import annotations

import numpy as np

from beamviz.beams import BeamBatch
from beamviz.hetero.depth_table import DepthTable
from beamviz.scene.prepare import MediaTable
from beamviz.shoot.media import exp_neg
from beamviz.shoot.phase import hg_eval
from beamviz.tracing import Walk

PARALLEL_EPS = 1e-5  # reject pairs with |ω_c × ω_b|² below this (shared with the GPU)
PAIRS_PER_CHUNK = 1 << 21


def kernel_1d(u: np.ndarray, r: float, kernel: str) -> np.ndarray:
    """Normalised 1D kernel on [-r, r] (∫K du = 1): box 1/(2r), Epanechnikov 3(1-u²/r²)/(4r)."""
    inside = np.abs(u) < r
    if kernel == "box":
        return np.where(inside, 0.5 / r, 0.0)
    if kernel == "epanechnikov":
        return np.where(inside, 0.75 * (1.0 - (u / r) ** 2) / r, 0.0)
    raise ValueError(f"unknown kernel {kernel!r}")


def _camera_optical_depth(walk: Walk, ray: np.ndarray, sigma_t: np.ndarray,
                          t: np.ndarray) -> np.ndarray:
    """Camera-ray optical depth (P, 3) at distance t (P,) along ray index `ray` (P,)."""
    bounds = walk.boundary_t[ray]
    lengths = np.diff(bounds, axis=1)
    table = np.concatenate([sigma_t, np.zeros((1, 3))])
    steps = np.clip(t[:, None] - bounds[:, :-1], 0.0, lengths)  # (P, K)
    return np.einsum("pk,pkc->pc", steps, table[walk.medium[ray]])


def medium_radiance(eye: np.ndarray, directions: np.ndarray, walk: Walk, beams: BeamBatch,
                    media: MediaTable, radius: float, kernel: str = "box",
                    grid_depth: DepthTable | None = None) -> np.ndarray:
    """Medium radiance (R, 3) along R camera rays from `eye` against every beam.

    Parameters
    ----------
    eye : (3,) float64, shared origin of the rays.
    directions : (R, 3) float64 unit ray directions.
    walk : the rays' media and first visible surface (`beamviz.tracing.walk`).
    beams : the pass's beams; their power is already divided by the pass's path count.
    radius : global beam radius of this pass, m.
    grid_depth : the rays' ray-marched optical depth through grid media (required when any
        medium is a grid). Beams in grid media are short (delta tracking), so their Tr_b/pdf
        is 1, and σs is taken at the blur point from the density.
    """
    n_rays = len(directions)
    out = np.zeros((n_rays, 3))
    if len(beams) == 0 or n_rays == 0:
        return out
    omega_b, length = beams["direction"], beams["length"]
    w0 = beams["origin"] - eye
    b_dot = np.einsum("bc,bc->b", w0, omega_b)
    m = np.cross(omega_b, w0)
    medium = beams["medium"]
    flux = beams["power"] * media.sigma_s[medium]  # Φ_b σs (× density at the blur point)
    grid_beam = media.heterogeneous[medium]
    sigma_t_beam = media.sigma_t_uniform[medium]  # zero for short beams in grid media
    rows_per_chunk = max(1, PAIRS_PER_CHUNK // len(beams))
    r2 = radius * radius
    for start in range(0, n_rays, rows_per_chunk):
        wc = directions[start:start + rows_per_chunk]
        cos = wc @ omega_b.T  # (R, B) dot products by BLAS; everything else only on survivors
        c = wc @ m.T
        sin2 = 1.0 - cos * cos
        # u < r  <=>  c² < r² sin²θ; together with the parallel guard this culls most pairs.
        ray, beam = np.nonzero((c * c < r2 * sin2) & (sin2 >= PARALLEL_EPS))
        if len(ray) == 0:
            continue
        cos, sin2, c = cos[ray, beam], sin2[ray, beam], c[ray, beam]
        a = np.einsum("pc,pc->p", wc[ray], w0[beam])
        t_b = (a - b_dot[beam] * cos) / sin2
        v_b = (a * cos - b_dot[beam]) / sin2
        ray = ray + start
        ok = (t_b > 0) & (t_b < walk.end_t[ray]) & (v_b > 0) & (v_b < length[beam])
        ray, beam, cos, sin2, c, t_b, v_b = (x[ok] for x in (ray, beam, cos, sin2, c, t_b, v_b))
        sin = np.sqrt(sin2)
        # Phase argument: scattering from ω_b into -ω_c, so 1 - cos θ = 1 + ω_c·ω_b, written
        # as sin²θ/(1 - ω_c·ω_b) when the beam comes at the eye (no cancellation).
        one_minus = np.where(cos < 0, sin2 / (1.0 - cos), 1.0 + cos)
        weight = kernel_1d(np.abs(c) / sin, radius, kernel) * hg_eval(one_minus,
                                                                      media.g[medium[beam]]) / sin
        tau = _camera_optical_depth(walk, ray, media.sigma_t_uniform, t_b)
        tau += v_b[:, None] * sigma_t_beam[beam]
        if grid_depth is not None:
            tau += grid_depth.at(ray, t_b)[:, None]
        scale = flux[beam]
        sel = np.flatnonzero(grid_beam[beam])
        if len(sel):
            blur_point = eye + w0[beam[sel]] + v_b[sel, None] * omega_b[beam[sel]]
            scale[sel] *= media.grid_density(medium[beam[sel]], blur_point)[:, None]
        with np.errstate(under="ignore"):  # light lost in thick media flushes to zero
            contrib = weight[:, None] * exp_neg(tau) * scale
        for ch in range(3):
            out[:, ch] += np.bincount(ray, weights=contrib[:, ch], minlength=n_rays)
    return out
