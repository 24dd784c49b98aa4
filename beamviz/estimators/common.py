"""Pieces shared by the point and beam estimators: normalised kernels in 1, 2 and 3
dimensions, the phase term towards the camera, the camera leg read from a `Walk` (interval
tables, optical depth at any t, which intervals scatter), stable integrals of a quadratic
times an exponential (the homogeneous closed forms, docs/theory.md §2.3–§2.8 and §6), and the
enumeration of stratified ray-marching samples inside a range of t.

Every function works on flat arrays of (ray, primitive) pairs, so the estimators stay fully
vectorised: only pairs that survive the acceleration structure's cull ever reach these.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from beamviz.estimators.bb1d import kernel_1d
from beamviz.scene.prepare import MediaTable
from beamviz.shoot.media import exp_neg
from beamviz.shoot.phase import hg_eval
from beamviz.tracing import Walk

__all__ = [
    "PAIRS_PER_CHUNK",
    "CameraLeg",
    "accumulate",
    "exp_poly_integral",
    "kernel_1d",
    "kernel_2d",
    "kernel_3d",
    "kernel_norm",
    "march_samples",
    "phase_to_camera",
]

PAIRS_PER_CHUNK = 1 << 20  # (ray, primitive) pairs evaluated at once (bounds peak memory)
SERIES_BELOW = 0.5  # |κL| below which φ_n uses its power series (no cancellation)
_SERIES_TERMS = 14  # (0.5)^14/14! ~ 1e-15: the series is exact to float64 there


def kernel_norm(dimension: int, radius: float, kernel: str) -> float:
    """Normalisation N of the D-dimensional kernel K(d) = N · profile(d) (docs/theory.md §1):
    box 1/(2r), 1/(πr²), 3/(4πr³); Epanechnikov 3/(4r), 2/(πr²), 15/(8πr³)."""
    r = radius
    table = {
        ("box", 1): 0.5 / r, ("box", 2): 1.0 / (math.pi * r * r),
        ("box", 3): 3.0 / (4.0 * math.pi * r ** 3),
        ("epanechnikov", 1): 0.75 / r, ("epanechnikov", 2): 2.0 / (math.pi * r * r),
        ("epanechnikov", 3): 15.0 / (8.0 * math.pi * r ** 3),
    }
    try:
        return table[(kernel, dimension)]
    except KeyError:
        raise ValueError(f"unknown kernel {kernel!r} in {dimension}D") from None


def _profile(d2: np.ndarray, radius: float, kernel: str) -> np.ndarray:
    r2 = radius * radius
    inside = d2 < r2
    if kernel == "box":
        return np.where(inside, 1.0, 0.0)
    return np.where(inside, 1.0 - d2 / r2, 0.0)


def kernel_2d(d2: np.ndarray, radius: float, kernel: str) -> np.ndarray:
    """Normalised disc kernel of radius r at squared distance d2 (∫ K dA = 1)."""
    return kernel_norm(2, radius, kernel) * _profile(d2, radius, kernel)


def kernel_3d(d2: np.ndarray, radius: float, kernel: str) -> np.ndarray:
    """Normalised ball kernel of radius r at squared distance d2 (∫ K dV = 1)."""
    return kernel_norm(3, radius, kernel) * _profile(d2, radius, kernel)


def phase_to_camera(cos: np.ndarray, sin2: np.ndarray, g: np.ndarray) -> np.ndarray:
    """HG f(ω, -ω_c) for light travelling along ω scattered towards the eye, given
    cos = ω·ω_c and sin² = 1 - cos². 1 - cos θ_scatter = 1 + ω·ω_c, written as
    sin²/(1 - ω·ω_c) when ω comes at the eye (no cancellation, docs/theory.md §6)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        near = sin2 / (1.0 - cos)
    return hg_eval(np.where(cos < 0, near, 1.0 + cos), g)


def _phi(x: np.ndarray, order: int) -> list[np.ndarray]:
    """φ_n(x) = ∫_0^1 u^n e^{-x u} du for n = 0..order (≤ 2) and x ≥ 0.

    φ_0 = -expm1(-x)/x is accurate for every x > 0 (expm1 does not cancel; docs/theory.md §6).
    For n ≥ 1 the upward recurrence φ_n = (n φ_{n-1} - e^{-x}) / x cancels at small x, so
    x < SERIES_BELOW uses the power series Σ_k (-x)^k / (k! (n + k + 1)) instead.
    """
    positive = x > 0
    xs = np.where(positive, x, 1.0)
    out = [np.where(positive, -np.expm1(-xs) / xs, 1.0)]
    if order == 0:
        return out
    e = exp_neg(xs)
    for n in range(1, order + 1):
        out.append((n * out[-1] - e) / xs)
    small = x < SERIES_BELOW
    if small.any():
        xm = x[small]
        term = np.ones_like(xm)  # (-x)^k / k!
        series = [np.zeros_like(xm) for _ in range(order)]
        for k in range(_SERIES_TERMS):
            for n in range(1, order + 1):
                series[n - 1] += term / (n + k + 1)
            term = term * (-xm) / (k + 1)
        for n in range(1, order + 1):
            out[n][small] = series[n - 1]
    return out


def exp_poly_integral(tau_a: np.ndarray, kappa: np.ndarray, length: np.ndarray,
                      c0: np.ndarray, c1: np.ndarray | None = None,
                      c2: np.ndarray | None = None) -> np.ndarray:
    """∫_0^L (c0 + c1 s + c2 s²) exp(-(τ_a + κ s)) ds, stable for every κL (docs/theory.md §6).

    tau_a : (P, 3) optical depth at s = 0; kappa : (P, 3) its slope in s (any sign);
    length : (P,) L ≥ 0; c0, c1, c2 : (P,) polynomial (the kernel profile along s; box:
    c0 = 1 only). Returns (P, 3).

    When κ < 0 the integral is taken from the other end (s' = L - s), so the exponential
    always decays from the end where it is largest: exp(-τ) never overflows, and
    -expm1/x never cancels.
    """
    L = length[:, None]
    if c1 is None and c2 is None:  # box kernel: no flip needed, φ0 is even-safe in form
        x = kappa * L
        phi0 = _phi(np.abs(x), 0)[0]
        # κ < 0: ∫_0^L e^{-τa - κs} ds = e^{-τa - κL} L φ0(|κ|L), from the larger end.
        start = np.where(kappa < 0, tau_a + x, tau_a)
        return exp_neg(start) * (c0[:, None] * L * phi0)
    zero = np.zeros_like(length)
    c1 = zero if c1 is None else c1
    c2 = zero if c2 is None else c2
    flip = kappa < 0
    # p(L - s') = (c0 + c1 L + c2 L²) + (-c1 - 2 c2 L) s' + c2 s'²
    d0 = np.where(flip, (c0 + c1 * length + c2 * length * length)[:, None], c0[:, None])
    d1 = np.where(flip, (-c1 - 2.0 * c2 * length)[:, None], c1[:, None])
    d2 = c2[:, None]
    start = np.where(flip, tau_a + kappa * L, tau_a)
    p0, p1, p2 = _phi(np.abs(kappa) * L, 2)
    poly = L * (d0 * p0 + L * (d1 * p1 + L * d2 * p2))
    return exp_neg(start) * np.maximum(poly, 0.0)


def epanechnikov_coefficients(offset: np.ndarray, base2: np.ndarray, slope2: np.ndarray,
                              radius: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Coefficients in s of the profile 1 - (base2 + slope2 (s + offset)²)/r², i.e. of
    1 - d²/r² along an integration variable whose squared kernel distance is
    base2 + slope2 (x - x_centre)², with s = x - A and offset = A - x_centre."""
    r2 = radius * radius
    c0 = 1.0 - (base2 + slope2 * offset * offset) / r2
    c1 = -2.0 * slope2 * offset / r2
    c2 = -slope2 / r2
    c0, c1, c2 = np.broadcast_arrays(c0, c1, c2)
    return c0, c1, c2


@dataclass(frozen=True)
class CameraLeg:
    """The camera rays' media, read from a `Walk`, as per-interval tables.

    bounds : (R, K + 1) interval ends along each ray (bounds[:, -1] may be FAR).
    sigma_t : (R, K, 3) σt of each interval (0 in vacuum).
    tau0 : (R, K, 3) optical depth from the eye to the start of each interval.
    medium : (R, K) medium id per interval (VACUUM = -1).
    scatters : (R, K) bool, the interval is in a scattering medium and before end_t.
    end_t : (R,) first visible surface.
    scatter_end : (R,) end of the last scattering interval (0 if none): ray marching and
        point-data chords never go past it.
    """

    bounds: np.ndarray
    sigma_t: np.ndarray
    tau0: np.ndarray
    medium: np.ndarray
    scatters: np.ndarray
    end_t: np.ndarray
    scatter_end: np.ndarray

    @property
    def intervals(self) -> int:
        return self.medium.shape[1]

    @staticmethod
    def from_walk(walk: Walk, media: MediaTable) -> CameraLeg:
        # Drop trailing intervals that no ray uses (most rays cross one or two media).
        used = np.diff(walk.boundary_t, axis=1) > 0
        k = max(1, int(np.flatnonzero(used.any(axis=0)).max() + 1) if used.any() else 1)
        bounds = walk.boundary_t[:, :k + 1]
        medium = walk.medium[:, :k]
        table = np.concatenate([media.sigma_t, np.zeros((1, 3))])
        sigma_t = table[medium]
        steps = np.diff(bounds, axis=1)[:, :, None] * sigma_t
        tau0 = np.concatenate([np.zeros_like(steps[:, :1]), np.cumsum(steps, axis=1)[:, :-1]],
                              axis=1)
        scat_table = np.concatenate([media.scatters, [False]])
        scatters = scat_table[medium] & (bounds[:, :-1] < walk.end_t[:, None]) \
            & (bounds[:, 1:] > bounds[:, :-1])
        ends = np.where(scatters, np.minimum(bounds[:, 1:], walk.end_t[:, None]), 0.0)
        return CameraLeg(bounds, sigma_t, tau0, medium, scatters, walk.end_t,
                         ends.max(axis=1))

    def locate(self, ray: np.ndarray, t: np.ndarray) -> np.ndarray:
        """Interval index (P,) holding distance t (P,) on ray `ray` (P,): bounds[k] ≤ t <
        bounds[k + 1]; K when t is past the last interval."""
        return np.sum(self.bounds[ray, 1:] <= t[:, None], axis=1)

    def depth(self, ray: np.ndarray, t: np.ndarray, k: np.ndarray | None = None) -> np.ndarray:
        """Optical depth (P, 3) from the eye to distance t along ray `ray` (all media
        crossed, docs/theory.md §1). `k` is the interval of t when already known."""
        if k is None:
            k = self.locate(ray, t)
        k = np.minimum(k, self.intervals - 1)
        into = np.maximum(t - self.bounds[ray, k], 0.0)
        return self.tau0[ray, k] + into[:, None] * self.sigma_t[ray, k]

    def in_scattering(self, ray: np.ndarray, t: np.ndarray, k: np.ndarray) -> np.ndarray:
        """Whether t (P,) lies in a scattering interval of its ray, before end_t."""
        inside = k < self.intervals
        kk = np.minimum(k, self.intervals - 1)
        return inside & self.scatters[ray, kk] & (t < self.end_t[ray]) & (t >= 0.0)


def accumulate(out: np.ndarray, ray: np.ndarray, contrib: np.ndarray) -> None:
    """out[ray] += contrib for repeated ray indices: (R, 3) += (P, 3) by bincount."""
    for ch in range(3):
        out[:, ch] += np.bincount(ray, weights=contrib[:, ch], minlength=len(out))


def march_samples(lo: np.ndarray, hi: np.ndarray, offset: np.ndarray,
                  step: float) -> tuple[np.ndarray, np.ndarray]:
    """Stratified ray-marching samples t_k = (k + ξ) Δ (k = 0, 1, ...) inside [lo, hi).

    lo, hi : (P,) range of each pair; offset : (P,) the pair's ray offset ξ in [0, 1).
    Returns (pair (S,), t (S,)): the pair each sample belongs to and its distance. Averaged
    over ξ, Σ_k Δ g(t_k) = ∫ g dt exactly, so marching adds noise but no bias.
    """
    k0 = np.ceil(lo / step - offset)
    k1 = np.ceil(hi / step - offset)  # first k with t_k ≥ hi
    count = np.maximum(k1 - k0, 0).astype(np.int64)
    total = int(count.sum())
    pair = np.repeat(np.arange(len(lo)), count)
    first = np.cumsum(count) - count
    k = k0[pair] + (np.arange(total) - first[pair])
    return pair, (k + offset[pair]) * step
