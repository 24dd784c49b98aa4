"""Figures of accuracy runs, drawn with matplotlib's Agg canvas (no display, no pyplot state).

- `plot_convergence`: rel RMSE against seconds, log-log, one curve per setting, the
  reference's noise dashed (and a second panel for a region of interest).
- `plot_error_vs_passes`: rel RMSE against passes with a theory slope drawn beside it.
- `plot_images`: tonemapped images side by side with one shared exposure.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence

import numpy as np

from beamviz.accuracy.curves import Curve
from beamviz.errors import BeamvizInputError


def require_matplotlib() -> None:
    """Raise a one-line input error naming the extra when matplotlib is missing, so that a
    command that ends in plots refuses before it does any work."""
    try:
        import matplotlib  # noqa: F401
    except ImportError as err:
        raise BeamvizInputError(
            f"matplotlib is needed for the plots ({err}); install the reference extra: "
            "pip install 'beamviz[reference]'") from None


def _figure(width: float, height: float):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), dpi=110, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def plot_convergence(curves: Sequence[Curve], path: str | os.PathLike, *, title: str,
                     noise: float = float("nan"), roi_noise: float = float("nan")) -> None:
    """Error (noise-corrected where the reference has halves) against render time; the
    dashed line is the reference's noise (where an uncorrected error would level off), the
    dotted one the resolution of the correction (corrected errors below it are not
    resolved)."""
    has_roi = any(c.roi for c in curves)
    panels = [("whole image", False, noise)] + ([("region of interest", True, roi_noise)]
                                                 if has_roi else [])
    fig = _figure(5.2 * len(panels), 4.0)
    axes = fig.subplots(1, len(panels), squeeze=False)[0]
    for ax, (name, roi, floor) in zip(axes, panels, strict=True):
        for c in curves:
            e = c.errors(roi=roi)
            ok = e > 0
            ax.loglog(np.asarray(c.seconds)[ok], e[ok], label=c.label, lw=1.4)
        if math.isfinite(floor) and floor > 0:
            ax.axhline(floor, color="0.4", ls="--", lw=1, label="reference noise")
        res = curves[0].resolution(roi=roi) if curves else float("nan")
        if math.isfinite(res) and res > 0:
            ax.axhline(res, color="0.4", ls=":", lw=1, label="resolution of the correction")
        for t in (0.10, 0.05, 0.02):
            ax.axhline(t, color="0.85", lw=0.8, zorder=0)
        ax.set_xlabel("render time (s)")
        ax.set_ylabel("relative RMSE")
        ax.set_title(f"{title} ({name})", fontsize=10)
        ax.grid(True, which="both", alpha=0.25)
        ax.legend(fontsize=8)
    fig.savefig(path)


def plot_error_vs_passes(series: Sequence[tuple[str, np.ndarray, np.ndarray]],
                         path: str | os.PathLike, *, title: str,
                         theory_slope: float | None = None) -> None:
    """series: (label, passes, rel RMSE); a dotted line of `theory_slope` through the first
    series' last point."""
    fig = _figure(5.4, 4.0)
    ax = fig.subplots()
    for label, n, e in series:
        ax.loglog(n, e, label=label, lw=1.4)
    if theory_slope is not None and series:
        _, n, e = series[0]
        x = np.array([n[len(n) // 8], n[-1]], float)
        ax.loglog(x, e[-1] * (x / x[-1]) ** theory_slope, "k:",
                  label=f"slope {theory_slope:g}")
    ax.set_xlabel("passes")
    ax.set_ylabel("relative RMSE")
    ax.set_title(title, fontsize=10)
    ax.grid(True, which="both", alpha=0.25)
    ax.legend(fontsize=8)
    fig.savefig(path)


def plot_images(images: Sequence[np.ndarray], titles: Sequence[str], path: str | os.PathLike,
                *, exposure: float | None = None) -> None:
    """Images side by side, tonemapped with one exposure (default: the first image's 99th
    percentile maps to 1)."""
    from beamviz.output.png import tonemap

    if exposure is None:
        top = float(np.percentile(images[0], 99.0))
        exposure = -math.log2(top) if top > 0 else 0.0
    lines = max(str(t).count("\n") + 1 for t in titles)
    fig = _figure(3.0 * len(images), 3.0 + 0.25 * lines)
    axes = fig.subplots(1, len(images), squeeze=False)[0]
    for ax, img, name in zip(axes, images, titles, strict=True):
        ax.imshow(tonemap(np.asarray(img), exposure), interpolation="nearest")
        ax.set_title(name, fontsize=9)
        ax.set_axis_off()
    fig.savefig(path)
