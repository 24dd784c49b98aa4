"""The CPU reference backend: evaluates one pass's image in float64 from its beams.

Medium radiance comes from the Beam×Beam 1D estimator against every camera ray; surfaces add
direct light from the lights and indirect light from surface photons; all are attenuated
along the camera ray through every medium it crosses. Where the plan says so, the rays go on
through mirrors and dielectrics (beamviz/camera_paths.py). This is the ground truth the GPU
backend is compared with.
"""

from __future__ import annotations

import time
from collections import defaultdict
from dataclasses import dataclass

import numpy as np

from beamviz.beams import BeamBatch, PointBatch, SurfacePhotonBatch
from beamviz.camera_paths import check_estimator, specular_image
from beamviz.estimators import registry
from beamviz.estimators.surface_direct import direct_radiance
from beamviz.estimators.surface_photons import photon_radiance
from beamviz.hetero.depth_table import DepthTable, march_table
from beamviz.plan import plan_for
from beamviz.progressive import parallel_radius, relative_widths
from beamviz.scene.camera import PinholeCamera
from beamviz.scene.prepare import PreparedScene
from beamviz.shoot.media import exp_neg
from beamviz.shoot.rng import STREAM_ESTIMATOR, STREAM_SHADOW_RAYS, pass_rng
from beamviz.shoot.tracking import march_step
from beamviz.tracing import Walk, walk


@dataclass(frozen=True)
class CameraFrame:
    """One pass's camera rays, traced on the CPU.

    directions : (H*W, 3) unit pixel ray directions (row-major from the top-left).
    walk : media crossed and the first visible surface of each ray.
    surface : (H*W, 3) direct light (and, when given, surface photons' indirect light)
        leaving the visible surfaces, attenuated to the eye.
    grid_depth : the rays' optical depth through grid media (None without grid media).
    """

    directions: np.ndarray
    walk: Walk
    surface: np.ndarray
    grid_depth: DepthTable | None = None  # ray-marched optical depth of the grid media


def trace_camera(prepared: PreparedScene, jitter: tuple[float, float], *,
                 shade_surfaces: bool = True, march_offset: float = 0.5,
                 shadow_offset: float = 0.5,
                 camera: PinholeCamera | None = None,
                 surface_photons: SurfacePhotonBatch | None = None,
                 surface_radius: float = 0.0, march_grids: bool = True) -> CameraFrame:
    """Trace the pixel rays of a pass (from `camera`, default the scene's): media, first
    surfaces, the ray-marched optical depth of grid media (samples shifted by `march_offset`
    of a step; skipped when neither `march_grids` nor `shade_surfaces` asks for it), and
    (unless another stage shades them) direct surface light (its shadow rays marched through
    grid media with phase `shadow_offset`) plus the indirect light of `surface_photons`
    gathered with radius `surface_radius`."""
    cam = prepared.camera if camera is None else camera
    media = prepared.media
    directions = cam.pixel_directions(jitter)
    origins = np.broadcast_to(cam.position, directions.shape)
    start = (prepared.camera_medium if cam is prepared.camera
             else int(prepared.medium_at(cam.position[None])[0]))  # a lens point's medium
    w = walk(prepared, origins, directions, np.full(len(directions), start))
    grid_depth = None
    # The march's optical depth is read by the CPU estimators and the CPU's surface shading;
    # the GPU's beam pass takes the camera's from its deep shadow map instead.
    if media.heterogeneous.any() and (shade_surfaces or march_grids):
        grid_depth = march_table(media, origins, directions, w.end_t, step=march_step(media),
                                 offset=march_offset)
    if not shade_surfaces:
        return CameraFrame(directions, w, np.zeros_like(directions), grid_depth)
    frame = CameraFrame(directions, w, np.zeros_like(directions), grid_depth)
    points = _visible_points(cam, frame)
    surface = direct_radiance(prepared, points, w.end_triangle, directions,
                              march_offset=shadow_offset)
    if surface_photons is not None and len(surface_photons):
        surface += photon_radiance(prepared, points, w.end_triangle, directions,
                                   surface_photons, surface_radius, prepared.settings.kernel)
    surface *= _camera_transmittance(prepared, frame)
    return CameraFrame(directions, w, surface, grid_depth)


def _visible_points(cam: PinholeCamera, frame: CameraFrame) -> np.ndarray:
    end = np.where(np.isfinite(frame.walk.end_t), frame.walk.end_t, 0.0)
    return cam.position + frame.directions * end[:, None]


def _camera_transmittance(prepared: PreparedScene, frame: CameraFrame) -> np.ndarray:
    """Tr(eye→first surface) (N, 3) through every medium the ray crosses."""
    end = np.where(np.isfinite(frame.walk.end_t), frame.walk.end_t, 0.0)
    tau = frame.walk.optical_depth(prepared.media.sigma_t_uniform, end)
    if frame.grid_depth is not None:
        tau += frame.grid_depth.at(np.arange(len(end)), end)[:, None]
    return exp_neg(tau)


class CpuBackend:
    """Float64 reference evaluation of a pass (see the module docstring), with any of the
    registered medium estimators (Beam×Beam 1D by default)."""

    name = "cpu"

    def __init__(self, prepared: PreparedScene, estimator: str = "bb1d") -> None:
        self.prepared = prepared
        self.estimator = registry.check_supported(estimator, prepared.media, "cpu",
                                                  prepared.settings.beam_width)
        check_estimator(estimator, prepared)
        self.blur_dimension = self.estimator.dimension
        self.needs_points = self.estimator.needs_points
        self.camera_paths = plan_for(prepared).camera_paths.on
        self.stage_seconds: dict[str, float] = defaultdict(float)

    def render_pass(self, beams: BeamBatch, radius: float, jitter: tuple[float, float],
                    points: PointBatch | None = None, pass_index: int = 1,
                    camera: PinholeCamera | None = None, *,
                    surface_photons: SurfacePhotonBatch | None = None,
                    surface_radius: float = 0.0) -> np.ndarray:
        """Image (H, W, 3) float64 of one pass: medium radiance + direct surface light +
        the indirect light of `surface_photons` (kernel radius `surface_radius`), seen from
        `camera` (default the scene's; a lens camera for depth of field)."""
        p = self.prepared
        cam = p.camera if camera is None else camera
        t0 = time.perf_counter()
        rng = pass_rng(p.settings.seed, pass_index, STREAM_ESTIMATOR)
        shadow_offset = float(pass_rng(p.settings.seed, pass_index, STREAM_SHADOW_RAYS).random())
        frame = trace_camera(p, jitter, march_offset=float(rng.random()), camera=cam,
                             shadow_offset=shadow_offset,
                             surface_photons=surface_photons, surface_radius=surface_radius)
        inputs = registry.EstimateInputs(
            cam.position, frame.directions, frame.walk, beams,
            points if points is not None else PointBatch.concatenate([]), p.media, radius,
            p.settings.kernel, rng, frame.grid_depth,
            parallel_radius=parallel_radius(radius, p.settings.radius),
            widths=relative_widths(beams, p.settings))
        radiance = self.estimator.evaluate(inputs) + frame.surface
        t1 = time.perf_counter()
        if self.camera_paths:
            radiance += specular_image(
                p, cam.position, frame.directions, frame.walk, frame.grid_depth, pass_index,
                beams, radius, parallel_radius=inputs.parallel_radius,
                surface_photons=surface_photons, surface_radius=surface_radius,
                shadow_offset=shadow_offset)
        self.stage_seconds["primary rays"] += t1 - t0
        self.stage_seconds["camera paths"] += time.perf_counter() - t1
        return radiance.reshape(cam.height, cam.width, 3)

    def pack_ahead(self, batches: tuple, camera: PinholeCamera) -> None:
        """Nothing to prepare: the CPU reads the batches as they are."""

    def close(self) -> None:
        """Nothing to release (the interface matches the GPU backend)."""
