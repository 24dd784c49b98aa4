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

import numpy as np

from beamviz.beams import BeamBatch, PointBatch, SurfacePhotonBatch
from beamviz.camera_paths import check_estimator, specular_image
from beamviz.camera_trace import trace_camera
from beamviz.estimators import registry
from beamviz.plan import plan_for
from beamviz.progressive import parallel_radius, relative_widths
from beamviz.scene.camera import PinholeCamera
from beamviz.scene.prepare import PreparedScene
from beamviz.shoot.rng import STREAM_ESTIMATOR, STREAM_SHADOW_RAYS, pass_rng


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
        self.shadow_maps_built = 0  # its grid transmittance is ray-marched, never mapped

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
