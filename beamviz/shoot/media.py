"""Free-flight sampling and transmittance in homogeneous media.

Chromatic σt uses one-sample spectral MIS (docs/theory.md §2.11, Tungsten's scheme): a channel c is
picked uniformly, the distance is drawn ∝ σt_c exp(-σt_c d), and weights divide by the pdf
averaged over channels. Weights are formed as ratios of exponentials in log space so thick
media never produce 0/0 (docs/theory.md §6).
"""

from __future__ import annotations

import math

import numba
import numpy as np

EXP_LIMIT = 700.0  # exp() argument cap: keeps ratios of tiny exponentials finite


def exp_neg(tau: np.ndarray) -> np.ndarray:
    """Transmittance exp(-τ) from optical depth τ ≥ 0; a very thick medium underflows to
    exactly 0, which is the answer, not an error."""
    with np.errstate(under="ignore"):
        return np.exp(-tau)


def sample_free_flight(sigma_t: np.ndarray, grey: np.ndarray, u_channel: np.ndarray,
                       u_distance: np.ndarray) -> np.ndarray:
    """Distances (N,) to the next collision; inf in a channel-free (σt = 0) draw.

    sigma_t : (N, 3) σt of the medium of each path.
    grey : (N,) bool, all channels equal (then the channel draw is irrelevant).
    """
    channel = np.where(grey, 0, np.minimum((u_channel * 3).astype(np.int64), 2))
    s = np.take_along_axis(sigma_t, channel[:, None], axis=1)[:, 0]
    with np.errstate(divide="ignore"):
        return np.where(s > 0, -np.log1p(-u_distance) / s, np.inf)


def _mean_relative_exp(sigma_t: np.ndarray, d: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """mean_c scale_c exp(-(σt_c - σt_λ) d) for each channel λ: (N, 3)."""
    with np.errstate(invalid="ignore"):
        diff = (sigma_t[:, None, :] - sigma_t[:, :, None]) * d[:, None, None]  # [n, λ, c]
    diff = np.nan_to_num(diff, nan=0.0)  # inf distance with equal σt: no difference
    return np.mean(scale[:, None, :] * np.exp(-np.clip(diff, -EXP_LIMIT, EXP_LIMIT)), axis=2)


def collision_weight(sigma_t: np.ndarray, sigma_s: np.ndarray, grey: np.ndarray,
                     d: np.ndarray) -> np.ndarray:
    """Throughput factor (N, 3) at a sampled collision: σs_λ Tr_λ(d) / pdf(d)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        grey_w = np.where(sigma_t > 0, sigma_s / sigma_t, 0.0)
        chroma = sigma_s / _mean_relative_exp(sigma_t, d, sigma_t)
    return np.where(grey[:, None], grey_w, np.nan_to_num(chroma, nan=0.0, posinf=0.0))


def pass_through_weight(sigma_t: np.ndarray, grey: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Throughput factor (N, 3) when no collision happens before distance d:
    Tr_λ(d) / P(no collision before d)."""
    ones = np.ones_like(sigma_t)
    with np.errstate(divide="ignore"):
        chroma = 1.0 / _mean_relative_exp(sigma_t, d, ones)
    return np.where(grey[:, None], 1.0, np.nan_to_num(chroma, posinf=0.0))


def box_span(box_min: np.ndarray, box_max: np.ndarray, origins: np.ndarray,
             directions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(t_in, t_out) (N,): the distances along rays (N, 3) between which they are inside
    boxes (N, 3) (slab test; t_in ≤ 0 for an origin inside, t_out < max(t_in, 0) for a ray
    that misses the box or has left it)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = (box_min - origins) / directions
        t2 = (box_max - origins) / directions
    # A ray parallel to a slab gives ±inf inside it and nan on its plane; nan counts as
    # inside (the slab does not limit the ray), so it is dropped by nanmax/nanmin.
    near = np.minimum(t1, t2)
    far = np.maximum(t1, t2)
    near = np.where(np.isnan(near), -np.inf, near).max(axis=1)
    far = np.where(np.isnan(far), np.inf, far).min(axis=1)
    return near, far


@numba.njit(cache=True, inline="always", error_model="numpy")
def slab_span(near, far, lo, hi, p, w):
    """One axis of `box_span` for one ray, compiled (the shooter's kernels and delta
    tracking call it per path, three times): (near, far) narrowed to the slab [lo, hi] of
    the ray p + t w. An axis whose distances are nan (a ray in the plane of one of the
    slab's faces) does not limit the span, as there."""
    t1 = (lo - p) / w
    t2 = (hi - p) / w
    if not math.isnan(t1) and not math.isnan(t2):
        near = max(near, min(t1, t2))
        far = min(far, max(t1, t2))
    return near, far


def box_exit(box_min: np.ndarray, box_max: np.ndarray, origins: np.ndarray,
             directions: np.ndarray, slack: float = 0.0) -> np.ndarray:
    """Distance (N,) at which rays from inside their boxes (N, 3), grown by `slack` on
    every side, leave them; 0 for an origin outside its box (it is not in there now, even
    if the ray would enter it later)."""
    near, far = box_span(box_min - slack, box_max + slack, origins, directions)
    return np.where((near <= 0.0) & (far >= 0.0), far, 0.0)
