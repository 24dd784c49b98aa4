"""The progressive schedule and the running average.

Radius rule (Knaus & Zwicker 2011, adopted by PPB; docs/theory.md §3.1), passes numbered from 1:
r_{i+1}^D = r_i^D (i + α)/(i + 1), i.e. r_i^D = r_1^D ∏_{k=1}^{i-1} (k + α)/(k + 1), with D the
blur dimension of the estimator (1 for Beam×Beam 1D).
"""

from __future__ import annotations

import math

import numpy as np

from beamviz.beams import BeamBatch
from beamviz.numerics import RADIUS_MIN
from beamviz.scene.model import RenderSettings


def radius_at(pass_index: int, r1: float, alpha: float, dimension: int = 1) -> float:
    """Radius of pass `pass_index` (≥ 1) from the exact product, floored at RADIUS_MIN.

    The product equals Γ(i + α) / (Γ(1 + α) Γ(i + 1)); it is evaluated through lgamma so
    thousands of passes cost nothing and do not accumulate rounding.
    """
    if pass_index < 1:
        raise ValueError(f"passes are numbered from 1, got {pass_index}")
    if not 0.0 < alpha <= 1.0:
        raise ValueError(f"alpha must be in (0, 1], got {alpha}")
    i = pass_index
    log_ratio = math.lgamma(i + alpha) - math.lgamma(1.0 + alpha) - math.lgamma(i + 1.0)
    return max(r1 * math.exp(log_ratio / dimension), RADIUS_MIN)


def parallel_radius(radius: float, r1: float) -> float:
    """Disc radius of the Beam×Beam 2D form that near-parallel Beam×Beam 1D pairs use
    (estimators/bb1d.py), given the pass's 1D radius r_i = r_1 ρ_i (ρ_i the product above).

    √(r_1 r_i) = r_1 √ρ_i is the r² rule (D = 2) from the same r_1 and α, so that form's
    variance, ∝ 1/r², also grows only as i^(1-α) and the average converges for every α;
    never below r_i.
    """
    return max(math.sqrt(radius * r1), radius)


def relative_widths(beams: BeamBatch, settings: RenderSettings) -> np.ndarray | None:
    """Each beam's widths (B, 2) at its start and end relative to r_1, with adaptive beam
    widths (render.beam_width); None with fixed ones, where every beam has r_1. A beam's
    kernel radius in pass i is r_i times these: the schedule scales every width by the same
    factor r_i / r_1, so each shrinks by the rule above and the estimate stays consistent."""
    if settings.beam_width != "adaptive":
        return None
    return beams["width"] / settings.radius


class RunningAverage:
    """Float64 running sum of per-pass images; `mean` is what the display shows.

    A float64 sum keeps the low bits over thousands of passes (docs/theory.md §4.4).
    """

    def __init__(self, shape: tuple[int, ...]) -> None:
        # Sum and count live in one tuple, replaced by a single assignment, so an interrupt
        # (a signal handler runs between bytecodes) never sees one updated without the other.
        self._state = (np.zeros(shape, np.float64), 0)

    def add(self, image: np.ndarray, passes: int = 1) -> None:
        """Add one pass image, or (`passes` > 1) the sum of that many pass images."""
        total, count = self._state
        self._state = (total + image, count + passes)

    def restore(self, total: np.ndarray, passes: int) -> None:
        """Continue from a saved sum of `passes` pass images (a checkpoint)."""
        if total.shape != self._state[0].shape:
            raise ValueError(f"sum of shape {total.shape}, expected {self._state[0].shape}")
        self._state = (np.array(total, np.float64), int(passes))

    @property
    def sum(self) -> np.ndarray:
        return self._state[0]

    @property
    def passes(self) -> int:
        return self._state[1]

    @property
    def mean(self) -> np.ndarray:
        total, passes = self._state
        return total / max(passes, 1)
