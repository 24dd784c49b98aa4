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

from beamviz.beams import SurfacePhotonBatch
from beamviz.gpu.grid import GridTextures
from beamviz.gpu.instances import InstanceBuffer, SplatPass
from beamviz.gpu.passes.surfaces import (
    CAMERA_DEPTH_UNIT,
    DISTANCE_UNIT,
    GRID_DEPTH_UNIT,
    TRIANGLE_BINDING,
    TRIANGLE_UNIT,
    SurfacePass,
)
from beamviz.gpu.shaders import DefineValue, ShaderLibrary
from beamviz.gpu.targets import CameraTextures, PassTarget
from beamviz.scene.camera import PinholeCamera
from beamviz.scene.prepare import DIFFUSE

#: passes/surface_photons.glsl per-instance attributes (locations 0, 1, 2), tightly packed.
SURFACE_PHOTON_INSTANCE_DTYPE = np.dtype([
    ("position", np.float32, 3),  # photon minus eye, m (the subtraction in float64)
    ("normal", np.float32, 3),    # unit normal turned toward the photon's arrival side
    ("flux", np.float32, 3),      # incident flux Φ, W
])


def pack_surface_photons(photons: SurfacePhotonBatch, eye: np.ndarray) -> np.ndarray:
    """Instances (N,) of SURFACE_PHOTON_INSTANCE_DTYPE, eye-relative (float64, then float32)."""
    out = np.zeros(len(photons), SURFACE_PHOTON_INSTANCE_DTYPE)
    out["position"] = photons["position"] - np.asarray(eye, float)
    out["normal"] = photons["normal"]
    out["flux"] = photons["power"]
    return out


class SurfacePhotonPass(SplatPass):
    """Owns the surface photon program and its reusable instance buffer."""

    def __init__(self, ctx: moderngl.Context, shaders: ShaderLibrary, *, kernel: str,
                 grid: GridTextures | None = None) -> None:
        self.ctx = ctx
        self.grid = grid
        defines: dict[str, DefineValue] = {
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
                                        _vertex_content)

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



def _vertex_content(program: moderngl.Program, buffer: moderngl.Buffer) -> tuple:
    return (buffer, "3f 3f 3f/i", "in_position", "in_normal", "in_flux")
