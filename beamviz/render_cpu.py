"""The CPU reference backend: evaluates one pass's image in float64 from its beams.

Medium radiance comes from the Beam×Beam 1D estimator against every camera ray; surfaces add
direct light from the lights; both are attenuated along the camera ray through every medium
it crosses. This is the ground truth the GPU backend is compared with.
"""

from __future__ import annotations

import numpy as np

from beamviz.beams import BeamBatch
from beamviz.estimators.bb1d import medium_radiance
from beamviz.estimators.surface_direct import direct_radiance
from beamviz.scene.prepare import PreparedScene
from beamviz.tracing import Walk, walk


def camera_walk(prepared: PreparedScene, directions: np.ndarray) -> Walk:
    """The camera rays' media and first visible surfaces."""
    cam = prepared.camera
    origins = np.broadcast_to(cam.position, directions.shape)
    start = np.full(len(directions), prepared.camera_medium)
    return walk(prepared, origins, directions, start)


class CpuBackend:
    """Float64 reference evaluation of a pass (see the module docstring)."""

    name = "cpu"

    def __init__(self, prepared: PreparedScene) -> None:
        self.prepared = prepared

    def render_pass(self, beams: BeamBatch, radius: float,
                    jitter: tuple[float, float]) -> np.ndarray:
        """Image (H, W, 3) float64 of one pass: medium radiance + direct surface light."""
        p = self.prepared
        cam = p.camera
        directions = cam.pixel_directions(jitter)
        w = camera_walk(p, directions)
        radiance = medium_radiance(cam.position, directions, w, beams, p.media, radius,
                                   p.settings.kernel)
        hit = np.isfinite(w.end_t)
        end = np.where(hit, w.end_t, 0.0)
        points = cam.position + directions * end[:, None]
        surface = direct_radiance(p, points, w.end_triangle, directions)
        surface *= np.exp(-w.optical_depth(p.media.sigma_t, end))
        return (radiance + surface).reshape(cam.height, cam.width, 3)

    def close(self) -> None:
        """Nothing to release (the interface matches the GPU backend)."""
