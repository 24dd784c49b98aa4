"""Free-flight sampling and transmittance in homogeneous media.

Chromatic σt uses one-sample spectral MIS (theory.md §2.11, Tungsten's scheme): a channel c is
picked uniformly, the distance is drawn ∝ σt_c exp(-σt_c d), and weights divide by the pdf
averaged over channels. Weights are formed as ratios of exponentials in log space so thick
media never produce 0/0 (theory.md §6).
"""

from __future__ import annotations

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
