"""The surface photon splat pass: each photon a camera-facing quad over its kernel's ball,
each fragment the 2D kernel estimate at the pixel's visible diffuse point
(passes/surface_photons.glsl), additively blended into the pass target.

The GPU twin of `beamviz.estimators.surface_photons.photon_radiance` times the camera leg's
transmittance: the same photons, radius and kernel give the same image up to float32
rounding. It reads what the surface pass (gpu/passes/surfaces.py) made for this pass: the
visible distance, the triangle index and the per-triangle records (normal, kind, albedo);
the camera leg's optical depth comes from `CameraTextures` (homogeneous media, exact) and,
with grid media, from this pass's deep shadow map, as the surface pass's direct light does.
"""

from __future__ import annotations

import moderngl
import numpy as np

from beamviz.gpu.grid import GridTextures
from beamviz.gpu.instances import InstanceBuffer, SplatPass
from beamviz.gpu.layouts import (
    CAMERA_DEPTH_UNIT,
    DISTANCE_UNIT,
    GRID_DEPTH_UNIT,
    SURFACE_PHOTON_INSTANCE_DTYPE,
    TRIANGLE_BINDING,
    TRIANGLE_UNIT,
    attribute_locations,
    surface_photon_vertex_content,
)
from beamviz.gpu.passes.surfaces import SurfacePass
from beamviz.gpu.shaders import DefineValue, ShaderLibrary
from beamviz.gpu.targets import CameraTextures, PassTarget
from beamviz.scene.camera import PinholeCamera
from beamviz.scene.prepare import DIFFUSE


class SurfacePhotonPass(SplatPass):
    """Owns the surface photon program and its reusable instance buffer."""

    def __init__(self, ctx: moderngl.Context, shaders: ShaderLibrary, *, kernel: str,
                 grid: GridTextures | None = None) -> None:
        self.ctx = ctx
        self.grid = grid
        defines: dict[str, DefineValue] = {
            **attribute_locations(SURFACE_PHOTON_INSTANCE_DTYPE),
            "TRIANGLE_BINDING": TRIANGLE_BINDING,
            "DISTANCE_UNIT": DISTANCE_UNIT,
            "TRIANGLE_UNIT": TRIANGLE_UNIT,
            "KIND_DIFFUSE": DIFFUSE,
        }
        if kernel == "epanechnikov":
            defines["KERNEL_EPANECHNIKOV"] = None
        if grid is not None:
            defines["GRID_MEDIA"] = None
        self.program = shaders.program(ctx, "passes/surface_photons.glsl", defines)
        self.instances = InstanceBuffer(ctx, self.program, SURFACE_PHOTON_INSTANCE_DTYPE,
                                        surface_photon_vertex_content)

    def execute(self, target: PassTarget, surfaces: SurfacePass,
                camera_textures: CameraTextures, camera: PinholeCamera, radius: float,
                jitter: tuple[float, float], near: float, far: float) -> None:
        """Splat the uploaded photons into `target` at the surfaces that `surfaces` found for
        this pass's pixel rays (run `surfaces.execute` first); `camera_textures` hold this
        pass's camera optical-depth layers."""
        if self.count == 0 or surfaces.triangle_count == 0:
            return
        uniforms: dict[str, object] = {"u_camera_depth": CAMERA_DEPTH_UNIT,
                                       "u_triangle_count": float(surfaces.triangle_count)}
        if self.grid is not None:
            uniforms.update(self.grid.uniforms(np.asarray(camera.position, float)),
                            u_grid_depth=GRID_DEPTH_UNIT)
            self.grid.bind_camera_map(GRID_DEPTH_UNIT)
        surfaces.distance.use(DISTANCE_UNIT)
        surfaces.triangle_index.use(TRIANGLE_UNIT)
        surfaces.triangle_records.bind_to_storage_buffer(TRIANGLE_BINDING)
        camera_textures.bind_depth(CAMERA_DEPTH_UNIT)
        self.instances.splat(target, camera, jitter, near, far, radius=radius,
                             layers=camera_textures.layers, uniforms=uniforms)
