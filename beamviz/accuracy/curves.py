"""Error-against-passes curves: one setting's measured errors after every pass, and the
expected curve of several independent runs. `converge` fills them and `plots` draws them;
neither needs the other."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from beamviz.accuracy import metrics


@dataclass
class Curve:
    """Error after every pass of one setting."""

    key: str  # the varied setting ("scene" when nothing varies)
    value: Any
    backend: str
    estimator: str
    passes: list[int] = field(default_factory=list)
    seconds: list[float] = field(default_factory=list)
    radius: list[float] = field(default_factory=list)
    full: list[metrics.ErrorReport] = field(default_factory=list)
    roi: list[metrics.ErrorReport] = field(default_factory=list)
    runs: int = 1  # independent runs (seeds) averaged into this curve

    @property
    def label(self) -> str:
        return "scene settings" if self.key == "scene" else f"{self.key}={self.value}"

    def errors(self, *, roi: bool = False, corrected: bool = True) -> np.ndarray:
        reports = self.roi if roi else self.full
        if corrected and reports and math.isfinite(reports[0].corrected_rel_rmse):
            return np.array([r.corrected_rel_rmse for r in reports])
        return np.array([r.rel_rmse for r in reports])

    def resolution(self, *, roi: bool = False) -> float:
        """Smallest corrected error the reference can resolve (NaN without halves)."""
        reports = self.roi if roi else self.full
        return reports[0].resolution_rel_rmse if reports else float("nan")

    def late_slope(self, *, roi: bool = False) -> float:
        """Log-log slope of the error against passes over the last four octaves of the run
        (passes N/16 … N, each octave weighted alike), using only errors above twice the
        reference's resolution (NaN with fewer than 8 passes or 3 usable points)."""
        n = np.asarray(self.passes)
        if len(n) < 8:
            return float("nan")
        e = self.errors(roi=roi)
        floor = self.resolution(roi=roi)
        e = np.where(e > (2.0 * floor if math.isfinite(floor) else 0.0), e, 0.0)
        return metrics.octave_slope(n, e, max(2, int(n[-1]) // 16), int(n[-1]))


def _mean_report(reports: list[metrics.ErrorReport]) -> metrics.ErrorReport:
    mse = float(np.mean([r.rel_mse for r in reports]))
    corrected = float(np.mean([r.corrected_rel_mse for r in reports]))
    first = reports[0]
    return metrics.ErrorReport(mse, metrics.rmse_of(mse), corrected, metrics.rmse_of(corrected)
                               if math.isfinite(corrected) else float("nan"),
                               first.noise_rel_rmse, first.resolution_rel_rmse)


def average_curves(curves: list[Curve]) -> Curve:
    """The expected error curve of independent runs of one setting: their MSEs (and times)
    averaged pass by pass over the passes every run reached. One run's error wanders with
    its rare bright passes; the average is what a setting should be judged by. (The
    reference's resolution does not average down: every run shares the reference.)"""
    if len(curves) == 1:
        return curves[0]
    n = min(len(c.passes) for c in curves)
    first = curves[0]
    out = Curve(first.key, first.value, first.backend, first.estimator,
                passes=first.passes[:n], runs=len(curves))
    out.seconds = [float(np.mean([c.seconds[k] for c in curves])) for k in range(n)]
    out.radius = first.radius[:n]
    out.full = [_mean_report([c.full[k] for c in curves]) for k in range(n)]
    if first.roi:
        out.roi = [_mean_report([c.roi[k] for c in curves]) for k in range(n)]
    return out
