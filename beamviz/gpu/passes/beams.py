"""The beam splat pass: instanced billboards with the Beam×Beam 1D kernel (passes/beams.glsl),
additively blended into the pass target."""

from __future__ import annotations

import moderngl
import numpy as np

from beamviz.gpu.camera_uniforms import affine_ray_uniforms
from beamviz.gpu.grid import GridTextures
from beamviz.gpu.instances import InstanceBuffer, SplatPass
from beamviz.gpu.layouts import BEAM_INSTANCE_DTYPE, attribute_locations, beam_vertex_content
from beamviz.gpu.shaders import ShaderLibrary
from beamviz.gpu.targets import CameraTextures, PassTarget
from beamviz.scene.camera import PinholeCamera

SURFACE_UNIT, DEPTH_UNIT, DENSITY_UNIT, GRID_DEPTH_UNIT = 0, 1, 2, 3
COVER_BILLBOARD, COVER_NEAR_PARALLEL = 0, 1  # the pass's two draws (passes/beams.glsl)
COVER_DEFINES = {"COVER_BILLBOARD": COVER_BILLBOARD, "COVER_NEAR_PARALLEL": COVER_NEAR_PARALLEL}
COVERS = (COVER_BILLBOARD, COVER_NEAR_PARALLEL)  # in draw order


class BeamSplatPass(SplatPass):
    """Owns the beam programs (one per draw), the reusable instance buffer and its vertex
    arrays.

    Each draw has its own program (the COVER define) rather than one program branching on a
    uniform: llvmpipe runs both sides of a branch for every fragment (masked SIMD), so the
    billboards' fragments paid for the near-parallel 2D form they never use (BENCHMARKS.md,
    "Beam pass fragment cost").
    """

    def __init__(self, ctx: moderngl.Context, shaders: ShaderLibrary, *, kernel: str,
                 plain_fill: bool = False, fill_only: bool = False,
                 grid: GridTextures | None = None, adaptive_widths: bool = False,
                 interval_sigma_t: np.ndarray | None = None, grey: bool = False) -> None:
        """`plain_fill` draws the reference quads (the 1 px guard band the pass had before)
        with a constant fragment (their fill-rate bound); `fill_only` draws the pass's own
        quads with it (so a sample query counts the fragments the pass shades); `grid`
        compiles the grid-medium variant (density and deep shadow map reads);
        `adaptive_widths` the variant whose fragments read each beam's widths (fixed widths
        skip that work); `interval_sigma_t` (gpu/medium_regions.py
        `single_interval_sigma_t`) the variant whose fragments read the camera's optical
        depth from `CameraTextures.interval` instead of its layers; `grey` (every medium's
        σt the same in all channels, `MediaTable.grey`) the variant with one exponential."""
        self.ctx = ctx
        self.grid = grid
        self.interval_sigma_t = interval_sigma_t
        defines: dict = {**COVER_DEFINES, **attribute_locations(BEAM_INSTANCE_DTYPE)}
        if kernel == "epanechnikov":
            defines["KERNEL_EPANECHNIKOV"] = None
        if grid is not None:
            defines["GRID_MEDIA"] = None
        if plain_fill:
            defines["PLAIN_FILL"] = None
        if fill_only:
            defines["FILL_ONLY"] = None
        if adaptive_widths:
            defines["ADAPTIVE_WIDTHS"] = None
        if interval_sigma_t is not None:
            defines["CAMERA_INTERVAL"] = None
        if grey:
            defines["GREY_MEDIA"] = None
        self.programs = {cover: shaders.program(ctx, "passes/beams.glsl",
                                                {**defines, "COVER": cover})
                         for cover in COVERS}
        self.program = self.programs[COVER_BILLBOARD]
        self.instances = InstanceBuffer(ctx, self.program, BEAM_INSTANCE_DTYPE,
                                        beam_vertex_content,
                                        programs=tuple(self.programs.values()))

    def execute(self, target: PassTarget, surface_distance: moderngl.Texture,
                camera_textures: CameraTextures, camera: PinholeCamera, radius: float,
                jitter: tuple[float, float], near: float, far: float, *,
                parallel_radius: float | None = None) -> None:
        """Splat the uploaded beams into `target`, occluded by `surface_distance` (R32F,
        distance along each pixel ray to the first visible surface; with `interval_sigma_t`
        the interval texel of `camera_textures`, which holds it too); near-parallel pairs
        use discs of `parallel_radius` (default `radius`; beamviz.estimators.bb1d)."""
        uniforms: dict[str, object] = {"u_surface_distance": SURFACE_UNIT,
                                       "u_camera_interval": SURFACE_UNIT,
                                       "u_camera_depth": DEPTH_UNIT,
                                       "u_parallel_radius": max(parallel_radius or radius,
                                                                radius),
                                       **affine_ray_uniforms(camera, jitter)}
        if self.grid is not None:
            uniforms.update(self.grid.uniforms(camera.position), u_density=DENSITY_UNIT,
                            u_grid_depth=GRID_DEPTH_UNIT)
            self.grid.bind(DENSITY_UNIT, GRID_DEPTH_UNIT)
        if self.interval_sigma_t is not None:
            uniforms["u_interval_sigma_t"] = tuple(self.interval_sigma_t)
            camera_textures.interval.use(SURFACE_UNIT)
        else:
            surface_distance.use(SURFACE_UNIT)
            camera_textures.bind_depth(DEPTH_UNIT)
        # Billboards (the 1D estimate), then the vanishing-point squares of the near-parallel
        # pairs (passes/beams.glsl COVER_*).
        for cover in COVERS:
            self.instances.splat(target, camera, jitter, near, far, radius=radius,
                                 layers=camera_textures.layers, uniforms=uniforms,
                                 program=self.programs[cover])

