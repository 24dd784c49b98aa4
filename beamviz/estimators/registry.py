"""The medium-radiance estimators by name, with their blur dimension and the photon data they
read, so the renderer picks the radius rule (r^D, theory.md §3.1) and what to shoot."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from beamviz.beams import BeamBatch, PointBatch
from beamviz.estimators import bb1d
from beamviz.hetero.depth_table import DepthTable
from beamviz.scene.prepare import MediaTable
from beamviz.tracing import Walk


@dataclass(frozen=True)
class EstimateInputs:
    """What every estimator gets for one pass.

    eye : (3,) camera position; directions : (R, 3) unit pixel rays; walk : their media and
    first visible surfaces; beams / points : the pass's photon data; radius : the pass's
    global radius (already reduced by the estimator's own rule); kernel : "box" or
    "epanechnikov"; rng : a generator private to this pass's camera side (ray marching
    offsets, distance samples).
    """

    eye: np.ndarray
    directions: np.ndarray
    walk: Walk
    beams: BeamBatch
    points: PointBatch
    media: MediaTable
    radius: float
    kernel: str
    rng: np.random.Generator
    grid_depth: DepthTable | None = None  # ray-marched optical depth through grid media


@dataclass(frozen=True)
class Estimator:
    name: str
    dimension: int  # blur dimension D of the radius rule r^D
    needs_points: bool  # shoot volume photons (point data) for this estimator
    evaluate: Callable[[EstimateInputs], np.ndarray]  # (R, 3) medium radiance
    description: str


def _bb1d(x: EstimateInputs) -> np.ndarray:
    return bb1d.medium_radiance(x.eye, x.directions, x.walk, x.beams, x.media, x.radius,
                                x.kernel, x.grid_depth)


ESTIMATORS: dict[str, Estimator] = {
    "bb1d": Estimator("bb1d", 1, False, _bb1d, "Beam×Beam 1D (progressive photon beams)"),
}


def get(name: str) -> Estimator:
    try:
        return ESTIMATORS[name]
    except KeyError:
        raise ValueError(f"unknown estimator {name!r}; known: {', '.join(ESTIMATORS)}") from None
