"""The medium-radiance estimators by name, with their blur dimension and the photon data they
read, so the renderer picks the radius rule (r^D, docs/theory.md §3.1) and what to shoot."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from beamviz.beams import BeamBatch, PointBatch
from beamviz.estimators import bb1d, beams2d, beams3d, points
from beamviz.estimators.common import CameraLeg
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
    offsets, distance samples); parallel_radius : the disc radius of Beam×Beam 1D's
    near-parallel pairs (`progressive.parallel_radius`; None: `radius`); widths : the beams'
    widths relative to the fixed radius with adaptive beam widths (bb1d only;
    `progressive.relative_widths`), None for fixed widths.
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
    parallel_radius: float | None = None
    widths: np.ndarray | None = None


@dataclass(frozen=True)
class Estimator:
    name: str
    dimension: int  # blur dimension D of the radius rule r^D
    needs_points: bool  # shoot volume photons (point data) for this estimator
    evaluate: Callable[[EstimateInputs], np.ndarray]  # (R, 3) medium radiance
    description: str


def _bb1d(x: EstimateInputs) -> np.ndarray:
    return bb1d.medium_radiance(x.eye, x.directions, x.walk, x.beams, x.media, x.radius,
                                x.kernel, x.grid_depth, parallel_radius=x.parallel_radius,
                                widths=x.widths)


def _require_homogeneous(name: str, media: MediaTable) -> None:
    """All estimators but bb1d assume constant σ per medium interval (their closed forms and
    transmittance): refuse grid media."""
    grid = getattr(media, "heterogeneous", None)
    if name != "bb1d" and grid is not None and np.any(grid):
        raise ValueError(f"estimator {name!r} supports homogeneous media only; this scene "
                         "has grid media (use bb1d)")


def _leg(x: EstimateInputs, name: str) -> CameraLeg:
    """The camera leg of the homogeneous-media estimators (all but bb1d)."""
    _require_homogeneous(name, x.media)
    return CameraLeg.from_walk(x.walk, x.media)


def _offsets(x: EstimateInputs) -> np.ndarray:
    """One ray-marching offset ξ ∈ [0, 1) per camera ray for this pass."""
    return x.rng.random(len(x.directions))


def _marched(fn, name: str, data: str) -> Callable[[EstimateInputs], np.ndarray]:
    def evaluate(x: EstimateInputs) -> np.ndarray:
        return fn(x.eye, x.directions, _leg(x, name), getattr(x, data), x.media, x.radius,
                  x.kernel, _offsets(x))
    return evaluate


def _exact(fn, name: str, data: str) -> Callable[[EstimateInputs], np.ndarray]:
    def evaluate(x: EstimateInputs) -> np.ndarray:
        return fn(x.eye, x.directions, _leg(x, name), getattr(x, data), x.media, x.radius,
                  x.kernel)
    return evaluate


# Query × Data (blur), docs/theory.md §2; `dimension` is the D of the radius rule r^D (§3.1).
ESTIMATORS: dict[str, Estimator] = {e.name: e for e in (
    Estimator("pp3d", 3, True, _marched(points.pp3d, "pp3d", "points"),
              "Point×Point 3D (volumetric photon mapping, ray marched)"),
    Estimator("bp2d", 2, True, _exact(points.bp2d, "bp2d", "points"),
              "Beam×Point 2D (beam radiance estimate)"),
    Estimator("bp3d", 3, True, _exact(points.bp3d, "bp3d", "points"),
              "Beam×Point 3D (camera chord through each photon's ball)"),
    Estimator("pb3d", 3, False, _marched(beams3d.pb3d, "pb3d", "beams"),
              "Point×Beam 3D (ray marched, beam chord in the ball)"),
    Estimator("pb2d", 2, False, _marched(beams2d.pb2d, "pb2d", "beams"),
              "Point×Beam 2D (ray marched, disc ⟂ the beam)"),
    Estimator("bb3d", 3, False, _exact(beams3d.bb3d, "bb3d", "beams"),
              "Beam×Beam 3D (exact beam chord, Gauss–Legendre along the ray)"),
    Estimator("bb2d-query", 2, False, _exact(beams2d.bb2d_query, "bb2d-query", "beams"),
              "Beam×Beam 2D, disc ⟂ the camera ray, integrated along the beam"),
    Estimator("bb2d-beam", 2, False, _exact(beams2d.bb2d_beam, "bb2d-beam", "beams"),
              "Beam×Beam 2D, disc ⟂ the beam, integrated along the camera ray"),
    Estimator("bb1d", 1, False, _bb1d, "Beam×Beam 1D (progressive photon beams)"),
)}


GPU_ESTIMATORS = ("bb1d", "bp2d")  # those the GPU backend draws (beam and point splats)


def get(name: str) -> Estimator:
    try:
        return ESTIMATORS[name]
    except KeyError:
        raise ValueError(f"unknown estimator {name!r}; known: {', '.join(ESTIMATORS)}") from None


def check_supported(name: str, media: MediaTable, backend: str,
                    beam_width: str = "fixed") -> Estimator:
    """The estimator `name`, or ValueError saying why `backend` ("cpu" or "gpu") cannot
    render it for a scene with these media and beam widths (render.beam_width)."""
    estimator = get(name)
    if beam_width != "fixed" and name != "bb1d":
        raise ValueError(f"estimator {name!r} has fixed radii only; render.beam_width = "
                         f"{beam_width!r} needs bb1d")
    if backend == "gpu" and name not in GPU_ESTIMATORS:
        raise ValueError(f"estimator {name!r} has no GPU implementation; the GPU backend "
                         f"draws {', '.join(GPU_ESTIMATORS)} (use the CPU backend)")
    _require_homogeneous(name, media)
    return estimator
