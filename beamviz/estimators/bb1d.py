"""Beam×Beam 1D (the PPB estimator, docs/theory.md §2.9), float64, over the (ray, beam) pairs the
spatial index proposes (estimators/spatial.py): pixel rays from one eye, or camera segments
after mirrors and dielectrics (docs/theory.md §12) from their own origins.

For camera ray x_c + t ω_c and beam x_b + v ω_b, with w0 = x_b - x_c, cos = ω_c·ω_b and
sin²θ = 1 - cos²:
    t_b = (w0·ω_c - (w0·ω_b) cos) / sin²θ     (closest point on the camera ray)
    v_b = ((w0·ω_c) cos - w0·ω_b) / sin²θ     (closest point on the beam)
    u   = |ω_c · (ω_b × w0)| / sinθ           (distance between the lines)
These are the §2.9 cross-product forms rewritten with (a×b)·(c×d) = (a·c)(b·d) - (a·d)(b·c),
so that every candidate pair costs a few dot products.
    L_m += K_r(u) σs f(ω_b, -ω_c) Φ_b Tr_c(t_b) Tr_b(v_b) / sinθ
for u < r, 0 < t_b < s (the first visible surface) and 0 < v_b < ℓ_b.

Near-parallel pairs (sin²θ < PARALLEL_EPS, beamviz.numerics) would put 1/sinθ and a division
by sin²θ into the sum, and dropping them (SmallUPBP's guard) removes all single scattering
around the axis of a collimated beam seen end-on: the forward peak of a sunbeam. They use the
Beam×Beam 2D estimate instead (docs/theory.md §2.7: a box disc ⟂ the camera ray, integrated along
the beam), which the segment lengths keep finite at any angle:
    L_m += σs f Φ_b / (π r₂²) ∫ Tr_c(t_c(v)) Tr_b(v) dv   over the chord d_c(v) < r₂,
with r₂ = progressive.parallel_radius (the r² rule from the same r₁ and α) and the chord
clipped to the beam and to 0 < t_c(v) < s. In the axial coordinate z = v + w0·ω_b, measured
from the foot P = w0 - (w0·ω_b) ω_b of the eye's perpendicular onto the beam line,
    d_c(z)² = sin²θ z² - 2 cos (P·ω_c) z + |P × ω_c|²,   t_c(z) = z cos + P·ω_c,
whose terms are accurate however small sin²θ is. The optical depth is linear along the chord
inside one medium, so ∫ Tr is exact from its two ends; in a grid medium the density varies
along the beam, and the chord is integrated by 4-point Gauss–Legendre (numerics.CHORD_*).
The GPU (shaders/passes/beams.glsl) evaluates the same formulas.

Adaptive beam widths (docs/theory.md §7, shoot/differentials.py) give each beam relative widths
(w_0, w_1) at its start and end: the pair's kernel radius is r (w_0 + (w_1 - w_0) v_b/ℓ_b),
linear along the beam as SmallUPBP's per-beam radii, so the kernel is normalised with the
radius at the blur point; a near-parallel pair's disc is r₂ (w_0 + w_1)/2, the beam's mean.
Pairs are culled first against the beam's larger end, which bounds the radius on it.
"""

from __future__ import annotations

import numpy as np

from beamviz.beams import BeamBatch
from beamviz.estimators.spatial import RayBins, segment_pairs
from beamviz.hetero.depth_table import DepthTable
from beamviz.numerics import CHORD_NODES, CHORD_WEIGHTS, PARALLEL_EPS
from beamviz.scene.prepare import MediaTable
from beamviz.shoot.media import exp_neg
from beamviz.shoot.phase import hg_eval
from beamviz.tracing import Walk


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


def medium_radiance(origins: np.ndarray, directions: np.ndarray, walk: Walk,
                    beams: BeamBatch, media: MediaTable, radius: float, kernel: str = "box",
                    grid_depth: DepthTable | None = None, *,
                    parallel_radius: float | None = None,
                    widths: np.ndarray | None = None) -> np.ndarray:
    """Medium radiance (R, 3) along R camera rays against the beams that come near them.

    Parameters
    ----------
    origins : (3,) float64, the eye all rays share (primary rays), or (R, 3) float64, one
        origin per ray (camera segments after a specular event).
    directions : (R, 3) float64 unit ray directions.
    walk : the rays' media and first visible surface (`beamviz.tracing.walk`).
    beams : the pass's beams; their power is already divided by the pass's path count.
    radius : global beam radius of this pass, m.
    parallel_radius : disc radius of the near-parallel pairs' 2D form, m (default `radius`;
        the renderer passes `progressive.parallel_radius`).
    widths : (B, 2) float64, optional: each beam's width at its start and its end relative
        to the fixed radius (adaptive beam widths; the module docstring); None: all 1.
    grid_depth : the rays' ray-marched optical depth through grid media (required when any
        medium is a grid). Beams in grid media are short (delta tracking), so their Tr_b/pdf
        is 1, and σs is taken at the blur point from the density.

    Candidate (ray, beam) pairs come from the spatial index (`spatial.RayBins` for rays from
    one eye, `spatial.segment_pairs` otherwise); only pairs whose lines pass within
    max(radius, parallel_radius) of each other (times the beams' largest relative width) can
    contribute, and the index lists them all.
    """
    n_rays = len(directions)
    out = np.zeros((n_rays, 3))
    if len(beams) == 0 or n_rays == 0:
        return out
    r_par = parallel_radius or radius
    origins = np.asarray(origins, float)
    shared = origins.ndim == 1
    medium = beams["medium"]
    flux = beams["power"] * media.sigma_s[medium]  # Φ_b σs (× density at the blur point)
    reach = max(radius, r_par) * (1.0 if widths is None else float(widths.max()))
    if shared:
        candidates = RayBins(origins, directions).segment_pairs(
            beams["origin"], beams["direction"], beams["length"], reach)
    else:
        ends = np.where(np.isfinite(walk.end_t), walk.end_t, np.inf)
        candidates = segment_pairs(origins, directions, ends, beams["origin"],
                                   beams["direction"], beams["length"], reach)
    for ray, beam in candidates:
        eye = origins if shared else origins[ray]
        _pairs(out, eye, directions[ray], ray, beam, beams, flux, walk, media, radius, r_par,
               kernel, grid_depth, widths)
    return out


def _pairs(out: np.ndarray, eye: np.ndarray, wc: np.ndarray, ray: np.ndarray,
           beam: np.ndarray, beams: BeamBatch, flux: np.ndarray, walk: Walk, media: MediaTable,
           radius: float, r_par: float, kernel: str, grid_depth: DepthTable | None,
           widths: np.ndarray | None) -> None:
    """Add the estimate of candidate pairs (ray, beam) (P,) to `out`; eye is (3,) or the
    pairs' ray origins (P, 3), wc their ray directions (P, 3); widths (B, 2) or None as in
    `medium_radiance`."""
    omega_b = beams["direction"][beam]
    w0 = beams["origin"][beam] - eye
    cos = np.einsum("pc,pc->p", wc, omega_b)
    sin2 = 1.0 - cos * cos
    b_dot = np.einsum("pc,pc->p", w0, omega_b)
    c = np.einsum("pc,pc->p", wc, np.cross(omega_b, w0))
    near = sin2 < PARALLEL_EPS
    if near.any():
        k = np.flatnonzero(near)
        disc = r_par if widths is None else r_par * widths[beam[k]].mean(axis=1)
        _near_parallel(out, eye if eye.ndim == 1 else eye[k], wc[k], ray[k], beam[k], cos[k],
                       sin2[k], beams, b_dot[k], w0[k] - b_dot[k, None] * omega_b[k], flux,
                       walk, media, disc, grid_depth)
    # u < r  <=>  c² < r² sin²θ, with the beam's largest r (the radius is linear along it)
    r_cull = radius if widths is None else radius * widths[beam].max(axis=1)
    keep = np.flatnonzero((c * c < r_cull * r_cull * sin2) & ~near)
    if len(keep) == 0:
        return
    ray, beam, cos, sin2, c, b_dot, wc, w0, omega_b = (
        x[keep] for x in (ray, beam, cos, sin2, c, b_dot, wc, w0, omega_b))
    a = np.einsum("pc,pc->p", wc, w0)
    t_b = (a - b_dot * cos) / sin2
    v_b = (a * cos - b_dot) / sin2
    ok = (t_b > 0) & (t_b < walk.end_t[ray]) & (v_b > 0) & (v_b < beams["length"][beam])
    if not ok.any():
        return
    ray, beam, cos, sin2, c, t_b, v_b, w0, omega_b = (
        x[ok] for x in (ray, beam, cos, sin2, c, t_b, v_b, w0, omega_b))
    if eye.ndim == 2:
        eye = eye[keep][ok]
    medium = beams["medium"][beam]
    sin = np.sqrt(sin2)
    r_pair = radius if widths is None else radius * (
        widths[beam, 0] + (widths[beam, 1] - widths[beam, 0]) * (v_b / beams["length"][beam]))
    # Phase argument: scattering from ω_b into -ω_c, so 1 - cos θ = 1 + ω_c·ω_b, written
    # as sin²θ/(1 - ω_c·ω_b) when the beam comes at the eye (no cancellation).
    one_minus = np.where(cos < 0, sin2 / (1.0 - cos), 1.0 + cos)
    weight = kernel_1d(np.abs(c) / sin, r_pair, kernel) * hg_eval(one_minus,
                                                                  media.g[medium]) / sin
    tau = _optical_depth(walk, media, grid_depth, ray, t_b, v_b,
                         media.sigma_t_uniform[medium])  # zero σt for short grid beams
    scale = flux[beam]
    sel = np.flatnonzero(media.heterogeneous[medium])
    if len(sel):
        origin = eye if eye.ndim == 1 else eye[sel]
        blur_point = origin + w0[sel] + v_b[sel, None] * omega_b[sel]
        scale[sel] *= media.grid_density(medium[sel], blur_point)[:, None]
    with np.errstate(under="ignore"):  # light lost in thick media flushes to zero
        contrib = weight[:, None] * exp_neg(tau) * scale
    _accumulate(out, ray, contrib)


def _accumulate(out: np.ndarray, ray: np.ndarray, contrib: np.ndarray) -> None:
    for ch in range(3):
        out[:, ch] += np.bincount(ray, weights=contrib[:, ch], minlength=len(out))


def _optical_depth(walk: Walk, media: MediaTable, grid_depth: DepthTable | None,
                   ray: np.ndarray, t: np.ndarray, v: np.ndarray,
                   sigma_t_beam: np.ndarray) -> np.ndarray:
    """Optical depth (P, 3) of both legs: the camera ray to t (every medium it crosses, grid
    media from the ray-marched table) plus the beam to v (zero σt for short grid beams)."""
    tau = _camera_optical_depth(walk, ray, media.sigma_t_uniform, t)
    tau += v[:, None] * sigma_t_beam
    if grid_depth is not None:
        tau += grid_depth.at(ray, t)[:, None]
    return tau


def _near_parallel(out: np.ndarray, eye: np.ndarray, wc: np.ndarray, ray: np.ndarray,
                   beam: np.ndarray, cos: np.ndarray, sin2: np.ndarray, beams: BeamBatch,
                   b_dot: np.ndarray, foot: np.ndarray, flux: np.ndarray, walk: Walk,
                   media: MediaTable, radius: float | np.ndarray,
                   grid_depth: DepthTable | None) -> None:
    """Add the Beam×Beam 2D estimate (module docstring) of near-parallel pairs to `out`;
    flux is per beam (Φ_b σs), the rest per pair: eye (3,) or (P, 3) the ray origins, b_dot
    = w0·ω_b and foot = P, the foot of the origin's perpendicular onto the beam line, and
    `radius`, the disc radius, when an array."""
    p = foot
    pc = np.einsum("pc,pc->p", p, wc)
    offset = np.cross(p, wc)
    dist2 = np.einsum("pc,pc->p", offset, offset)
    z0, z1 = _chord(sin2, -cos * pc, dist2 - radius * radius)
    length = beams["length"][beam]
    z0, z1 = np.maximum(z0, b_dot), np.minimum(z1, b_dot + length)
    # Inside the camera ray: t_c(z) = z cos + P·ω_c in (0, s), with |cos| ≈ 1 here.
    with np.errstate(invalid="ignore"):  # inf - P·ω_c where the ray meets no surface
        za, zb = -pc / cos, (walk.end_t[ray] - pc) / cos
    z0, z1 = np.maximum(z0, np.minimum(za, zb)), np.minimum(z1, np.maximum(za, zb))
    keep = z1 > z0
    if not keep.any():
        return
    ray, beam, cos, sin2, pc, z0, z1, b_dot, p = (
        x[keep] for x in (ray, beam, cos, sin2, pc, z0, z1, b_dot, p))
    if eye.ndim == 2:
        eye = eye[keep]
    if np.ndim(radius):
        radius = radius[keep]
    medium = beams["medium"][beam]
    sigma_t_beam = media.sigma_t_uniform[medium]
    one_minus = np.where(cos < 0, sin2 / (1.0 - cos), 1.0 + cos)
    weight = hg_eval(one_minus, media.g[medium]) / (np.pi * radius * radius)
    span = z1 - z0
    chord = np.zeros((len(ray), 3))
    grid = media.heterogeneous[medium]
    flat = np.flatnonzero(~grid)
    if len(flat):  # τ is linear along the chord: ∫ e^-τ = span e^-min τ (1 - e^-|Δτ|)/|Δτ|
        ends = [_optical_depth(walk, media, grid_depth, ray[flat], z * cos[flat] + pc[flat],
                               z - b_dot[flat], sigma_t_beam[flat]) for z in (z0[flat], z1[flat])]
        rise = np.abs(ends[1] - ends[0])
        with np.errstate(invalid="ignore", divide="ignore"):
            ratio = np.where(rise > 1e-12, -np.expm1(-rise) / rise, 1.0 - 0.5 * rise)
        chord[flat] = span[flat, None] * exp_neg(np.minimum(*ends)) * ratio
    for k in np.flatnonzero(grid):  # density varies along the beam: Gauss–Legendre
        z = 0.5 * (z0[k] + z1[k]) + 0.5 * span[k] * CHORD_NODES
        rays = np.full(len(z), ray[k])
        tau = _optical_depth(walk, media, grid_depth, rays, z * cos[k] + pc[k], z - b_dot[k],
                             np.broadcast_to(sigma_t_beam[k], (len(z), 3)))
        density = media.grid_density(np.full(len(z), medium[k]),
                                     (eye if eye.ndim == 1 else eye[k]) + p[k]
                                     + z[:, None] * beams["direction"][beam[k]])
        chord[k] = 0.5 * span[k] * (CHORD_WEIGHTS * density) @ exp_neg(tau)
    with np.errstate(under="ignore"):
        contrib = weight[:, None] * flux[beam] * chord
    _accumulate(out, ray, contrib)


def _chord(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The interval (z0, z1) where a z² + 2 b z + c < 0 (a ≥ 0, possibly 0), empty as z1 ≤ z0.

    Roots in the cancellation-free form q = -(b + sign(b) √(b² - ac)): c/q and q/a, the
    second one at ±∞ when a = 0 (a line); q = 0 leaves c < 0 everywhere or nowhere.
    """
    disc = b * b - a * c
    root = np.sqrt(np.maximum(disc, 0.0))
    q = -(b + np.where(b >= 0, root, -root))
    with np.errstate(divide="ignore", invalid="ignore"):
        near_root = c / q
        far_root = np.where(a > 0, q / a, np.copysign(np.inf, q))
    z0, z1 = np.minimum(near_root, far_root), np.maximum(near_root, far_root)
    whole = q == 0
    z0 = np.where(whole, np.where(c < 0, -np.inf, 0.0), z0)
    z1 = np.where(whole, np.where(c < 0, np.inf, 0.0), z1)
    empty = (disc < 0) & (a > 0)
    return np.where(empty, 0.0, z0), np.where(empty, 0.0, z1)
