"""The photon point splat pass: camera-facing disc quads with the Beam×Point 2D kernel (the
beam radiance estimate, passes/points.glsl), additively blended into the pass target.

The GPU twin of `beamviz.estimators.points.bp2d`: the same photons, radius and kernel give
the same image up to float32 rounding. Homogeneous media only (the camera leg's optical
depth comes from `CameraTextures`' per-interval layers).
"""

from __future__ import annotations

import moderngl

from beamviz.gpu.instances import InstanceBuffer, SplatPass
from beamviz.gpu.layouts import (
    POINT_INSTANCE_DTYPE,
    attribute_locations,
    point_vertex_content,
)
from beamviz.gpu.shaders import ShaderLibrary
from beamviz.gpu.targets import CameraTextures, PassTarget
from beamviz.scene.camera import PinholeCamera

SURFACE_UNIT, DEPTH_UNIT, SCATTER_UNIT = 0, 1, 2


class PointSplatPass(SplatPass):
    """Owns the point program and its reusable instance buffer."""

    def __init__(self, ctx: moderngl.Context, shaders: ShaderLibrary, *, kernel: str) -> None:
        self.ctx = ctx
        defines: dict = attribute_locations(POINT_INSTANCE_DTYPE)
        if kernel == "epanechnikov":
            defines["KERNEL_EPANECHNIKOV"] = None
        self.program = shaders.program(ctx, "passes/points.glsl", defines)
        self.instances = InstanceBuffer(ctx, self.program, POINT_INSTANCE_DTYPE,
                                        point_vertex_content)

    def execute(self, target: PassTarget, surface_distance: moderngl.Texture,
                camera_textures: CameraTextures, camera: PinholeCamera, radius: float,
                jitter: tuple[float, float], near: float, far: float) -> None:
        """Splat the uploaded photons into `target`, occluded by `surface_distance` (R32F,
        distance along each pixel ray to the first visible surface). `camera_textures` must
        hold this pass's optical-depth and scattering layers (`upload(..., scatters)`)."""
        surface_distance.use(SURFACE_UNIT)
        camera_textures.bind_depth(DEPTH_UNIT)
        camera_textures.bind_scatters(SCATTER_UNIT)
        self.instances.splat(target, camera, jitter, near, far, radius=radius,
                             layers=camera_textures.layers,
                             uniforms={"u_surface_distance": SURFACE_UNIT,
                                       "u_camera_depth": DEPTH_UNIT,
                                       "u_camera_scatters": SCATTER_UNIT})

