"""(camera ray, photon point) and (camera ray, photon beam) pairs with their geometry.

The acceleration structure (`spatial.RayBins`) proposes candidates; this module computes,
for each, the quantities every estimator needs and drops the pairs whose kernel support
cannot touch the ray.

Points (docs/theory.md §2.2): w = x_i - x_c, t_i = w·ω_c, d_i² = |w × ω_c|² (the cross product
keeps d_i accurate far from the eye), chord half-length h = √(r² - d_i²).

Beams (docs/theory.md §2.9, the forms of bb1d.py): w0 = x_b - x_c, a = w0·ω_c, β = w0·ω_b,
cos = ω_c·ω_b, sin²θ = 1 - cos², m = ω_b × w0 and c = ω_c·m, so that
    u² = c²/sin²θ,  t_b = (a - β cos)/sin²θ,  v_b = (a cos - β)/sin²θ.
The squared distance from the ray point x_t to the beam line is u² + sin²θ (t - t_b)², and
from the beam point x_b + vω_b to the camera line u² + sin²θ (v - v_b)², so the
cylinder of radius r is crossed for |t - t_b| < H and |v - v_b| < H, H = √((r² - u²)/sin²θ).
The beam parameter of the ray point is v(t) = t cos - β. Pairs with sin²θ < SIN2_PARALLEL are
treated as exactly parallel: the line distance is then |m| (constant) and H = ∞; the
segment length bounds every range, so nothing is singular.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from beamviz.estimators.spatial import RayBins

SIN2_PARALLEL = 1e-12  # below this sin²θ a pair is handled as exactly parallel
COS_ZERO = 1e-15  # |cos| below this: the ray crosses the beam at a right angle


@dataclass(frozen=True)
class PointPairs:
    """Surviving (ray, point) pairs: d2 < r² (the ray crosses the point's ball)."""

    ray: np.ndarray
    point: np.ndarray
    t: np.ndarray  # (P,) projection t_i of the point on the ray
    d2: np.ndarray  # (P,) squared distance from the point to the ray line
    cos: np.ndarray  # (P,) ω_i·ω_c


def point_pairs(bins: RayBins, directions: np.ndarray, position: np.ndarray,
                direction: np.ndarray, radius: float) -> Iterator[PointPairs]:
    """Pairs whose ball of radius `radius` around the point meets the ray line at t > -r."""
    r2 = radius * radius
    for ray, pt in bins.sphere_pairs(position, radius):
        wc = directions[ray]
        w = position[pt] - bins.eye
        t = np.einsum("pc,pc->p", w, wc)
        d2 = np.sum(np.cross(w, wc) ** 2, axis=1)
        ok = (d2 < r2) & (t > -radius)
        ray, pt, t, d2, wc = ray[ok], pt[ok], t[ok], d2[ok], wc[ok]
        cos = np.einsum("pc,pc->p", direction[pt], wc)
        yield PointPairs(ray, pt, t, d2, cos)


@dataclass(frozen=True)
class BeamPairs:
    """Surviving (ray, beam) pairs: the line distance u < r (or parallel within r)."""

    ray: np.ndarray
    beam: np.ndarray
    cos: np.ndarray  # ω_c·ω_b
    sin2: np.ndarray  # 1 - cos²
    parallel: np.ndarray  # bool, sin² < SIN2_PARALLEL
    a: np.ndarray  # w0·ω_c: camera parameter of the beam origin's projection
    beta: np.ndarray  # w0·ω_b
    u2: np.ndarray  # squared line distance (|m|² when parallel)
    t_b: np.ndarray  # closest point on the camera line (0 when parallel)
    v_b: np.ndarray  # closest point on the beam line (0 when parallel)
    half: np.ndarray  # H = √((r² - u²)/sin²θ), inf when parallel

    def axis_distance2(self, idx: np.ndarray, t: np.ndarray) -> np.ndarray:
        """Squared distance from the ray points x_t of pairs `idx` to their beam lines."""
        return np.where(self.parallel[idx], self.u2[idx],
                        self.u2[idx] + self.sin2[idx] * (t - self.t_b[idx]) ** 2)

    def select(self, keep: np.ndarray) -> BeamPairs:
        return BeamPairs(*(getattr(self, f)[keep] for f in self.__dataclass_fields__))

    def camera_range(self, length: np.ndarray, v_lo: float, v_hi: float,
                     t_max: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """[lo, hi] of t where x_t is inside the cylinder and v(t) ∈ [v_lo, ℓ + v_hi]
        (v_lo = 0, v_hi = 0: the flat-ended cylinder; -r, r: a box around the capsule),
        clipped to [0, t_max]."""
        lo = np.where(self.parallel, -np.inf, self.t_b - self.half)
        hi = np.where(self.parallel, np.inf, self.t_b + self.half)
        s_lo, s_hi = linear_range(self.beta, self.cos, v_lo, length + v_hi)
        return np.maximum.reduce([lo, s_lo, np.zeros_like(lo)]), \
            np.minimum.reduce([hi, s_hi, t_max])

    def beam_range(self, length: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """[lo, hi] of v where the beam point is inside the camera ray's cylinder, clipped
        to [0, ℓ]."""
        lo = np.where(self.parallel, 0.0, np.maximum(self.v_b - self.half, 0.0))
        hi = np.where(self.parallel, length, np.minimum(self.v_b + self.half, length))
        return lo, hi


def linear_range(beta, cos, v_lo, v_hi):
    """t-range where t cos - β ∈ [v_lo, v_hi]."""
    flat = np.abs(cos) < COS_ZERO
    safe = np.where(flat, 1.0, cos)
    t1, t2 = (v_lo + beta) / safe, (v_hi + beta) / safe
    inside = (-beta >= v_lo) & (-beta <= v_hi)
    lo = np.where(flat, np.where(inside, -np.inf, np.inf), np.minimum(t1, t2))
    hi = np.where(flat, np.where(inside, np.inf, -np.inf), np.maximum(t1, t2))
    return lo, hi


def beam_pairs(bins: RayBins, directions: np.ndarray, origin: np.ndarray,
               direction: np.ndarray, length: np.ndarray, radius: float
               ) -> Iterator[BeamPairs]:
    """Pairs whose camera line passes within `radius` of the beam line, from the
    candidates of `bins.segment_pairs` (each (ray, beam) pair at most once)."""
    r2 = radius * radius
    w0_all = origin - bins.eye
    m_all = np.cross(direction, w0_all)
    beta_all = np.einsum("bc,bc->b", w0_all, direction)
    m2_all = np.einsum("bc,bc->b", m_all, m_all)
    for ray, beam in bins.segment_pairs(origin, direction, length, radius):
        wc = directions[ray]
        cos = np.einsum("pc,pc->p", wc, direction[beam])
        sin2 = np.maximum(1.0 - cos * cos, 0.0)
        c = np.einsum("pc,pc->p", wc, m_all[beam])
        parallel = sin2 < SIN2_PARALLEL
        ok = np.where(parallel, m2_all[beam] < r2, c * c < r2 * sin2)
        ray, beam, cos, sin2, c, parallel, wc = (x[ok] for x in (ray, beam, cos, sin2, c,
                                                                  parallel, wc))
        a = np.einsum("pc,pc->p", wc, w0_all[beam])
        beta = beta_all[beam]
        s = np.where(parallel, 1.0, sin2)
        u2 = np.where(parallel, m2_all[beam], c * c / s)
        t_b = np.where(parallel, 0.0, (a - beta * cos) / s)
        v_b = np.where(parallel, 0.0, (a * cos - beta) / s)
        half = np.where(parallel, np.inf, np.sqrt(np.maximum(r2 - u2, 0.0) / s))
        yield BeamPairs(ray, beam, cos, sin2, parallel, a, beta, u2, t_b, v_b, half)
