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
from beamviz.camera import PinholeCamera
from beamviz.estimators.surface_photons import NORMAL_COS_MIN
from beamviz.gpu.camera_uniforms import pixel_ray_uniforms
from beamviz.gpu.grid import GridTextures
from beamviz.gpu.passes.surfaces import (
    CAMERA_DEPTH_UNIT,
    DISTANCE_UNIT,
    GRID_DEPTH_UNIT,
    TRIANGLE_BINDING,
    TRIANGLE_UNIT,
    SurfacePass,
)
from beamviz.gpu.shaders import DefineValue, ShaderLibrary
from beamviz.gpu.targets import CameraTextures, PassTarget, mat4_bytes
from beamviz.scene.prepare import DIFFUSE

#: passes/surface_photons.glsl per-instance attributes (locations 0, 1, 2), tightly packed.
SURFACE_PHOTON_INSTANCE_DTYPE = np.dtype([
    ("position", np.float32, 3),  # photon minus eye, m (the subtraction in float64)
    ("normal", np.float32, 3),    # unit normal turned toward the photon's arrival side
    ("flux", np.float32, 3),      # incident flux Φ, W
])
INITIAL_CAPACITY = 4096  # photons; the instance buffer doubles when a pass needs more


def pack_surface_photons(photons: SurfacePhotonBatch, eye: np.ndarray) -> np.ndarray:
    """Instances (N,) of SURFACE_PHOTON_INSTANCE_DTYPE, eye-relative (float64, then float32)."""
    out = np.zeros(len(photons), SURFACE_PHOTON_INSTANCE_DTYPE)
    out["position"] = photons["position"] - np.asarray(eye, float)
    out["normal"] = photons["normal"]
    out["flux"] = photons["power"]
    return out


class SurfacePhotonPass:
    """Owns the surface photon program and its reusable instance buffer."""

    def __init__(self, ctx: moderngl.Context, shaders: ShaderLibrary, *, kernel: str,
                 grid: GridTextures | None = None) -> None:
        self.ctx = ctx
        self.grid = grid
        defines: dict[str, DefineValue] = {
            "NORMAL_COS_MIN": NORMAL_COS_MIN,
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
        self.capacity = 0
        self.count = 0
        self.buffer: moderngl.Buffer | None = None
        self.vao: moderngl.VertexArray | None = None

    def upload(self, instances: np.ndarray) -> None:
        """Write this pass's photons, growing (by doubling) only when they do not fit."""
        assert instances.dtype == SURFACE_PHOTON_INSTANCE_DTYPE
        self.count = len(instances)
        if self.count > self.capacity or self.buffer is None:
            self.capacity = max(INITIAL_CAPACITY, self.capacity)
            while self.capacity < self.count:
                self.capacity *= 2
            self._release_buffers()
            self.buffer = self.ctx.buffer(
                reserve=self.capacity * SURFACE_PHOTON_INSTANCE_DTYPE.itemsize)
            self.vao = self.ctx.vertex_array(self.program, [
                (self.buffer, "3f 3f 3f/i", "in_position", "in_normal", "in_flux")])
        if self.count:
            self.buffer.write(instances.tobytes())

    def execute(self, target: PassTarget, surfaces: SurfacePass,
                camera_textures: CameraTextures, camera: PinholeCamera, radius: float,
                jitter: tuple[float, float], near: float, far: float) -> None:
        """Splat the uploaded photons into `target` at the surfaces that `surfaces` found for
        this pass's pixel rays (run `surfaces.execute` first); `camera_textures` hold this
        pass's camera optical-depth layers."""
        if self.count == 0 or surfaces.triangle_count == 0:
            return
        eye = np.asarray(camera.position, float)
        values = {
            **pixel_ray_uniforms(camera, jitter),
            "u_radius": radius,
            "u_pixel_angle": 2.0 * camera.tan_half_fov / camera.height,
            "u_layers": camera_textures.layers,
            "u_camera_depth": CAMERA_DEPTH_UNIT,
            "u_triangle_count": float(surfaces.triangle_count),
        }
        if self.grid is not None:
            values.update(self.grid.uniforms(eye), u_grid_depth=GRID_DEPTH_UNIT)
            self.grid.bind_camera_map(GRID_DEPTH_UNIT)
        self.program["u_camera_to_clip"].write(mat4_bytes(
            camera.world_to_clip_camera_relative(near, far, jitter)))
        for name, value in values.items():
            uniform = self.program.get(name, None)  # absent when the variant does not use it
            if uniform is not None:
                uniform.value = value
        surfaces.distance.use(DISTANCE_UNIT)
        surfaces.triangle_index.use(TRIANGLE_UNIT)
        surfaces.triangle_records.bind_to_storage_buffer(TRIANGLE_BINDING)
        camera_textures.bind_depth(CAMERA_DEPTH_UNIT)
        target.fbo.use()
        self.ctx.disable(moderngl.DEPTH_TEST | moderngl.CULL_FACE)
        self.ctx.enable(moderngl.BLEND)
        self.ctx.blend_func = moderngl.ONE, moderngl.ONE
        self.ctx.blend_equation = moderngl.FUNC_ADD
        self.vao.render(moderngl.TRIANGLE_STRIP, vertices=4, instances=self.count)
        self.ctx.disable(moderngl.BLEND)

    def _release_buffers(self) -> None:
        if self.vao is not None:
            self.vao.release()
        if self.buffer is not None:
            self.buffer.release()
        self.vao = self.buffer = None

    def release(self) -> None:
        self._release_buffers()
