"""The error report of `beamviz render --reference`: the running image against a reference,
measured after every pass (relative RMSE over the image and a region, with the reference's
own noise beside it when its two halves are on disk)."""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

import numpy as np

from beamviz.accuracy import metrics
from beamviz.accuracy.mitsuba_scene import surface_pixels
from beamviz.accuracy.reference import load_reference
from beamviz.errors import BeamvizInputError
from beamviz.scene.prepare import PreparedScene


class LiveError:
    """Measures images against one reference; `describe` formats the latest measurement."""

    def __init__(self, measure: Callable[[np.ndarray], dict[str, float]]) -> None:
        self._measure = measure
        self.last: dict[str, float] = {}

    @classmethod
    def open(cls, path: Path, roi: str | None, prepared: PreparedScene) -> LiveError:
        """Load `path` and check it fits the render (size, region), before anything runs."""
        reference = load_reference(path)
        cam = prepared.camera
        shape = (cam.height, cam.width)
        if reference.image.shape[:2] != shape:
            h, w = reference.image.shape[:2]
            raise BeamvizInputError(f"--reference {path}: {w}×{h} pixels, the render is "
                                    f"{cam.width}×{cam.height}")
        try:
            mask = metrics.parse_roi(roi, shape, lambda: surface_pixels(prepared))
        except ValueError as err:
            raise BeamvizInputError(f"--roi {roi}: {err}") from None
        try:
            return cls(metrics.live_error(reference.image, reference.variance, mask))
        except ValueError as err:
            raise BeamvizInputError(f"--reference {path}: {err}") from None

    def measure(self, image: np.ndarray) -> dict[str, float]:
        self.last = self._measure(image)
        return self.last

    def describe(self, *, short: bool = False) -> str:
        """'rel RMSE 3.1 % (reference noise 0.4 %); roi rel RMSE 4.0 % (…)'; `short` for a
        progress bar."""
        parts = []
        for prefix, label in (("", "rel RMSE"), ("roi_", "roi rel RMSE")):
            if f"{prefix}rel_rmse" not in self.last:
                continue
            text = f"{label} {_percent(self.last[f'{prefix}rel_rmse'])}"
            noise = self.last.get(f"{prefix}noise_rel_rmse")
            if noise is not None and not short:
                text += (f" (without the reference's noise "
                         f"{_percent(self.last[f'{prefix}corrected_rel_rmse'])}; reference "
                         f"noise {_percent(noise)})")
            parts.append(text)
        return "; ".join(parts)


def _percent(value: float) -> str:
    return "n/a" if math.isnan(value) else f"{100.0 * value:.2f} %"
