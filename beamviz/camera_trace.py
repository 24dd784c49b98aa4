"""One pass's pixel rays traced on the CPU: the media each ray crosses and its first
visible surface (`tracing.walk`), the grid media's ray-marched optical depth, and the
direct light (plus surface photons) leaving that surface toward the eye.

Both backends use it: the CPU reference for every pixel, the GPU backend where it cannot
shade a scene's surfaces itself (and bench, for the camera textures it times against). It
sits above the estimators it shades with and below both backends, which are siblings.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from beamviz.beams import SurfacePhotonBatch
from beamviz.estimators.surface_direct import direct_radiance
from beamviz.estimators.surface_photons import photon_radiance
from beamviz.hetero.depth_table import DepthTable, march_table
from beamviz.scene.camera import PinholeCamera
from beamviz.scene.prepare import PreparedScene
from beamviz.shoot.media import exp_neg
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
