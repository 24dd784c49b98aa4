"""Statistics for comparing a beamviz render with a Mitsuba reference.

Both images are Monte Carlo estimates, so each comparison carries both noises:

- Mitsuba's pixels are independent (box filter, independent sampler); the variance of its
  image comes from its two halves (`Reference.variance`).
- beamviz's pixels are not independent (one beam crosses many pixels, one jitter offset moves
  the whole image), but its passes are. The variance of a block mean (or of the image mean)
  of the running average is estimated from the spread of that block's per-pass values:
  Var(mean of N passes) ≈ Σ (x_i − x̄)² / (N (N − 1)). Passes differ in radius, so this also
  holds a little of the bias's drift between passes: it errs on the large side.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import stats

from beamviz.accuracy import metrics
from beamviz.accuracy.reference import Reference
from beamviz.render import Renderer


@dataclass(frozen=True)
class BeamvizRun:
    """The running average after `passes` passes and the variances of its block means
    (Hb, Wb, 3) and of its image mean (3,)."""

    image: np.ndarray
    block_variance: np.ndarray
    mean_variance: np.ndarray
    passes: int
    block: int


def render_beamviz(prepared, backend, passes: int, block: int = 4,
                   snapshots: tuple[int, ...] = ()) -> tuple[BeamvizRun, dict[int, np.ndarray]]:
    """Render `passes` passes, tracking per-pass block means; also return the running
    average after each pass in `snapshots`."""
    renderer = Renderer(prepared, backend)
    s1 = s2 = m1 = m2 = 0.0
    kept = {}
    try:
        for i in range(1, passes + 1):
            x = renderer.run_pass(i)
            b = metrics.block_means(x, block)
            m = x.mean(axis=(0, 1))
            s1, s2, m1, m2 = s1 + b, s2 + b * b, m1 + m, m2 + m * m
            if i in snapshots:
                kept[i] = renderer.image.copy()
    finally:
        renderer.close()
    n = passes

    def var_of_mean(a, a2):
        return np.maximum(a2 / n - (a / n) ** 2, 0.0) / (n - 1)

    return (BeamvizRun(renderer.image.copy(), var_of_mean(s1, s2), var_of_mean(m1, m2), n,
                       block), kept)


@dataclass(frozen=True)
class Agreement:
    """How a beamviz run and a reference agree.

    mean_rel_diff : (3,) beamviz image mean / reference mean − 1.
    mean_z : (3,) that difference over its combined standard error.
    block_z_max : largest |z| over the lit block means and channels; `block_z_limit` is the
        two-sided 1 % level with a Šidák correction for that many comparisons.
    block_rel_rmse : rel RMSE of the block means, the reference's noise removed.
    pixel_rel_rmse : the same for single pixels.
    """

    mean_rel_diff: np.ndarray
    mean_z: np.ndarray
    block_z_max: float
    block_z_limit: float
    block_z_rms: float
    block_rel_rmse: float
    pixel_rel_rmse: float
    reference_noise: float

    def describe(self) -> str:
        return (f"mean rel diff {np.array2string(self.mean_rel_diff, precision=4)} "
                f"(z {np.array2string(self.mean_z, precision=2)}), block |z| max "
                f"{self.block_z_max:.2f} (limit {self.block_z_limit:.2f}, rms "
                f"{self.block_z_rms:.2f}), block rel RMSE {self.block_rel_rmse:.4f}, pixel "
                f"rel RMSE {self.pixel_rel_rmse:.4f} (reference noise "
                f"{self.reference_noise:.4f})")


def compare(run: BeamvizRun, ref: Reference, *, lit_fraction: float = 1e-3) -> Agreement:
    var = ref.variance
    assert var is not None, "the reference needs its two halves"
    mean_ref = metrics.mean_radiance(ref.image)
    diff = metrics.mean_radiance(run.image) - mean_ref
    se = np.sqrt(metrics.mean_standard_error(var) ** 2 + run.mean_variance)
    b = run.block
    xb, rb = metrics.block_means(run.image, b), metrics.block_means(ref.image, b)
    vb = metrics.block_means(var, b) / (b * b) + run.block_variance
    lit = rb > lit_fraction * rb.max()
    with np.errstate(divide="ignore", invalid="ignore"):
        z = np.where(lit, (xb - rb) / np.sqrt(vb), 0.0)
    n = int(lit.sum())
    limit = float(stats.norm.isf(0.5 * (1.0 - (1.0 - 0.01) ** (1.0 / max(n, 1)))))
    return Agreement(
        mean_rel_diff=diff / mean_ref, mean_z=diff / se,
        block_z_max=float(np.abs(z[lit]).max()), block_z_limit=limit,
        block_z_rms=float(np.sqrt(np.mean(z[lit] ** 2))),
        block_rel_rmse=metrics.block_rel_rmse(run.image, ref.image, b, var),
        pixel_rel_rmse=metrics.rmse_of(metrics.corrected_rel_mse(run.image, ref.image, var)),
        reference_noise=ref.noise_rel_rmse())
