"""The surface pass: which surface every pixel ray sees first, and the direct light that
leaves it toward the eye (the GPU twin of beamviz/estimators/surface_direct.py).

It owns the scene's visible triangles on the GPU (eye-relative float32, made in float64),
one shadow map per light (gpu/shadow_maps.py), the media regions that the light legs'
transmittance is computed against (gpu/medium_regions.py), and two film-sized targets:

- ``distance`` (R32F): distance along each pixel ray from the eye to the first visible
  surface, ``beamviz.tracing.FAR`` where there is none (what the beam pass occludes with);
- ``radiance`` (RGBA32F): direct light leaving diffuse surfaces toward the eye, attenuated
  along the camera ray; alpha is 1 where a surface is seen.

Per frame it runs two raster steps: a visibility pass (passes/surfaces.glsl: depth-tested
triangles writing the ray distance and the triangle index) and a deferred shading pass
(passes/surface_shade.glsl: one full-screen triangle, so each pixel is shaded exactly once
however deep the scene's overdraw). The shadow lookup uses a slope-scaled bias
(passes/shadow_lookup.glsl), so shadows differ from the CPU's exact shadow rays only along
their edges.

Light-leg transmittance is analytic per fragment: the optical depth is the sum of chord ×
(σt inside − σt outside) over the regions (passes/surface_media.glsl). When a boundary cannot
be a region (a mesh), the pass reports ``supported = False`` with ``unsupported_reason``,
still writes ``distance`` and leaves ``radiance`` at 0, so the caller keeps the CPU's
surface shading. The block records and bindings it shares with GLSL are in gpu/layouts.py.
"""

from __future__ import annotations

import moderngl
import numpy as np

from beamviz.gpu.camera_uniforms import pixel_ray_uniforms
from beamviz.gpu.grid import GridTextures
from beamviz.gpu.layouts import (
    CAMERA_DEPTH_UNIT,
    DISTANCE_UNIT,
    GRID_DEPTH_UNIT,
    LIGHT_BINDING,
    LIGHT_RECORD_DTYPE,
    MAP_CUBE,
    MAP_ORTHOGRAPHIC,
    MAP_PERSPECTIVE,
    MAX_LIGHTS,
    PLANE_BINDING,
    PLANE_DTYPE,
    POSITION_LOCATION,
    REGION_BINDING,
    REGION_BOX,
    REGION_POLYTOPE,
    REGION_RECORD_DTYPE,
    SHADOW_UNIT,
    TRIANGLE_BINDING,
    TRIANGLE_RECORD_DTYPE,
    TRIANGLE_UNIT,
    VERTEX_BINDING,
)
from beamviz.gpu.medium_regions import boundary_regions, regions_seen_from
from beamviz.gpu.shaders import DefineValue, ShaderLibrary, set_uniform, write_uniform
from beamviz.gpu.shadow_maps import (
    ShadowMap,
    box_corners,
    build_shadow_map,
    cube_basis,
    shadow_map_resolution,
)
from beamviz.gpu.targets import CameraTextures, mat4_bytes, to_gl_rows
from beamviz.scene.camera import PinholeCamera
from beamviz.scene.prepare import (
    DIELECTRIC,
    DIFFUSE,
    LIGHT_DIRECTIONAL,
    LIGHT_POINT,
    LIGHT_SPOT,
    MIRROR,
    NULL,
    PreparedScene,
)
from beamviz.tracing import FAR

# ---------------------------------------------------------------------------------------------
# The pass


class SurfacePass:
    """Visibility and direct surface light of the film's pixel rays (see the module docstring).

    Parameters
    ----------
    ctx, shaders
        The context and the shader library.
    prepared
        The scene; its triangles, surfaces, lights and media are uploaded once.
    shadow_resolution
        Texels per side of each shadow-map tile (a cube has six tiles); by default each
        light's is sized from the film (`shadow_map_resolution`). Lowered if the map would
        exceed the driver's largest texture.

    Attributes
    ----------
    supported : bool
        False when the scene's light legs cannot be done on the GPU (a mesh-bounded medium);
        `radiance` then stays 0 and `unsupported_reason` says why. `distance` is always valid.
    distance : moderngl.Texture
        R32F, film-sized (GL rows, bottom first): distance to the first visible surface, FAR
        where none.
    radiance : moderngl.Texture
        RGBA32F, film-sized: direct light toward the eye (rgb), 1 where a surface is seen (a).
    shadow_maps : tuple of ShadowMap, one per light (empty when not supported).
    regions : tuple of MediumRegion used for light-leg transmittance.
    """

    def __init__(
        self,
        ctx: moderngl.Context,
        shaders: ShaderLibrary,
        prepared: PreparedScene,
        *,
        shadow_resolution: int | None = None,
    ) -> None:
        if prepared.lights.count > MAX_LIGHTS:
            raise ValueError(
                f"{prepared.scene.source}: {prepared.lights.count} lights exceed "
                f"the surface pass's cap of {MAX_LIGHTS}"
            )
        if shadow_resolution is not None and shadow_resolution < 1:
            raise ValueError(f"shadow_resolution must be >= 1, got {shadow_resolution}")
        self.ctx = ctx
        self.prepared = prepared
        cam = prepared.camera
        self.size = (cam.width, cam.height)

        visible = prepared.surfaces.kind[prepared.triangle_surface] != NULL
        self.triangles = prepared.triangles[visible]  # (T, 3, 3) float64, world
        if len(self.triangles) >= 2**24:
            raise ValueError(
                f"{len(self.triangles)} triangles: the triangle index target "
                "holds exact indices only below 2^24"
            )
        self.triangle_count = len(self.triangles)
        surface = prepared.triangle_surface[visible]
        records = np.zeros(max(self.triangle_count, 1), TRIANGLE_RECORD_DTYPE)
        records["normal"][: self.triangle_count] = prepared.triangle_normal[visible]
        records["kind"][: self.triangle_count] = prepared.surfaces.kind[surface]
        records["albedo"][: self.triangle_count] = prepared.surfaces.albedo[surface]
        corner_normals = prepared.vertex_normal[visible]
        for corner, name in enumerate(("normal_a", "normal_b", "normal_c")):
            records[name][: self.triangle_count] = corner_normals[:, corner]
        self.triangle_records = ctx.buffer(records.tobytes())
        if self.triangle_count:
            lo = self.triangles.reshape(-1, 3).min(0)
            hi = self.triangles.reshape(-1, 3).max(0)
            self._geometry_corners = box_corners(lo, hi)
        else:
            self._geometry_corners = np.zeros((1, 3))

        self._boundaries = boundary_regions(prepared)
        regions, reason = regions_seen_from(self._boundaries, prepared)
        self.supported = reason is None
        self.unsupported_reason = reason
        self.regions = regions
        planes = [r.planes for r in regions if r.kind == REGION_POLYTOPE]
        first, self._plane_ranges = 0, []
        for r in regions:
            self._plane_ranges.append((first, len(r.planes)))
            first += len(r.planes)
        plane_rows = np.zeros(max(first, 1), PLANE_DTYPE)
        if planes:
            stacked = np.concatenate(planes)
            plane_rows["normal"][:first] = stacked[:, :3]
            plane_rows["offset"][:first] = stacked[:, 3]
        self.planes = ctx.buffer(plane_rows.tobytes())

        defines = self._defines()
        self.grid: GridTextures | None = None  # set by the backend for grid media
        if prepared.media.heterogeneous.any():
            defines["GRID_MEDIA"] = None
        self.visibility_program = shaders.program(ctx, "passes/surfaces.glsl", defines)
        self.shade_program = shaders.program(ctx, "passes/surface_shade.glsl", defines)
        self.shadow_program = shaders.program(
            ctx, "passes/shadow_depth.glsl", {"POSITION_LOCATION": POSITION_LOCATION}
        )

        # Film-sized targets: the visibility pass writes distance and triangle index.
        width, height = self.size
        self.distance = ctx.texture((width, height), 1, dtype="f4")
        self.triangle_index = ctx.texture((width, height), 1, dtype="f4")
        self.radiance = ctx.texture((width, height), 4, dtype="f4")
        for tex in (self.distance, self.triangle_index, self.radiance):
            tex.filter = (moderngl.NEAREST, moderngl.NEAREST)
        self._depth = ctx.depth_renderbuffer((width, height))
        self.visibility_fbo = ctx.framebuffer(
            color_attachments=[self.distance, self.triangle_index], depth_attachment=self._depth
        )
        self.radiance_fbo = ctx.framebuffer(color_attachments=[self.radiance])

        self._eye: np.ndarray | None = None
        self.positions: moderngl.Buffer | None = None
        self.visibility_vao: moderngl.VertexArray | None = None
        self.shade_vao = ctx.vertex_array(self.shade_program, [])
        self.light_block = ctx.buffer(
            reserve=max(prepared.lights.count, 1) * LIGHT_RECORD_DTYPE.itemsize
        )
        self.region_block = ctx.buffer(reserve=max(len(regions), 1) * REGION_RECORD_DTYPE.itemsize)
        self._upload_positions(cam.position)

        # Shadow maps, once: the scene and its lights do not move; none where no diffuse
        # surface can receive direct light (the plan's shadow_maps stage).
        self._forced_resolution = shadow_resolution
        self.shadow_maps: tuple[ShadowMap, ...] = ()
        if self.supported and bool(np.any(prepared.surfaces.kind == DIFFUSE)):
            max_texture = int(ctx.info["GL_MAX_TEXTURE_SIZE"])
            self.shadow_maps = tuple(
                build_shadow_map(
                    ctx,
                    self.shadow_program,
                    prepared,
                    i,
                    self.triangles,
                    shadow_resolution or shadow_map_resolution(prepared, i),
                    max_texture,
                )
                for i in range(prepared.lights.count)
            )

    def adopt(self, prepared: PreparedScene) -> bool:
        """Take `prepared`, another view of the same world at the same film size, keeping
        every GL resource (triangles, lights, regions, shadow maps), where nothing here
        depends on what changed: False (and nothing changed) where the camera moved into or
        out of an opaque boundary between media (the regions change) or a shadow map would
        now be sized differently (`shadow_map_resolution`), so the result always equals a pass
        built for `prepared` from scratch."""
        cam = prepared.camera
        if prepared.engine is not self.prepared.engine or (cam.width, cam.height) != self.size:
            return False
        regions, reason = regions_seen_from(self._boundaries, prepared)
        if reason != self.unsupported_reason or len(regions) != len(self.regions) or any(
            a is not b for a, b in zip(regions, self.regions, strict=True)
        ):
            return False  # the camera moved into or out of an opaque boundary
        if self._forced_resolution is None and any(
            smap.resolution != shadow_map_resolution(prepared, i)
            for i, smap in enumerate(self.shadow_maps)
        ):
            return False
        self.prepared = prepared
        return True

    def _defines(self) -> dict[str, DefineValue]:
        return {
            "POSITION_LOCATION": POSITION_LOCATION,
            "TRIANGLE_BINDING": TRIANGLE_BINDING,
            "PLANE_BINDING": PLANE_BINDING,
            "VERTEX_BINDING": VERTEX_BINDING,
            "LIGHT_BINDING": LIGHT_BINDING,
            "REGION_BINDING": REGION_BINDING,
            "DISTANCE_UNIT": DISTANCE_UNIT,
            "TRIANGLE_UNIT": TRIANGLE_UNIT,
            "SHADOW_UNIT": SHADOW_UNIT,
            "LIGHT_DEPTH_UNIT": SHADOW_UNIT + max(self.prepared.lights.count, 1),
            "LIGHT_COUNT": max(self.prepared.lights.count, 1),
            "REGION_COUNT": len(self.regions),
            "KIND_NULL": NULL,
            "KIND_DIFFUSE": DIFFUSE,
            "KIND_MIRROR": MIRROR,
            "KIND_DIELECTRIC": DIELECTRIC,
            "LIGHT_POINT": LIGHT_POINT,
            "LIGHT_SPOT": LIGHT_SPOT,
            "LIGHT_DIRECTIONAL": LIGHT_DIRECTIONAL,
            "MAP_PERSPECTIVE": MAP_PERSPECTIVE,
            "MAP_CUBE": MAP_CUBE,
            "MAP_ORTHOGRAPHIC": MAP_ORTHOGRAPHIC,
            "REGION_BOX": REGION_BOX,
            "REGION_POLYTOPE": REGION_POLYTOPE,
        }

    def _upload_positions(self, eye: np.ndarray) -> None:
        """Eye-relative vertex positions: float64 subtraction, then float32."""
        eye = np.asarray(eye, float)
        if self._eye is not None and np.array_equal(eye, self._eye):
            return
        if self.visibility_vao is not None:
            self.visibility_vao.release()
        if self.positions is not None:
            self.positions.release()
        self.visibility_vao = self.positions = None
        if self.triangle_count:
            rel = np.ascontiguousarray((self.triangles - eye).reshape(-1, 3), np.float32)
            self.positions = self.ctx.buffer(rel.tobytes())
            self.visibility_vao = self.ctx.vertex_array(
                self.visibility_program, [(self.positions, "3f", "in_position")]
            )
        self._eye = eye.copy()

    def _light_records(self, eye: np.ndarray) -> np.ndarray:
        lights = self.prepared.lights
        rec = np.zeros(max(lights.count, 1), LIGHT_RECORD_DTYPE)
        n = lights.count
        rec["position"][:n] = lights.position - eye
        rec["kind"][:n] = lights.kind
        rec["direction"][:n] = lights.direction
        rec["cos_max"][:n] = lights.cos_max
        rec["intensity"][:n] = lights.intensity
        rec["aperture_radius"][:n] = lights.aperture_radius
        for i, smap in enumerate(self.shadow_maps):
            rec["map_right"][i], rec["map_up"][i], rec["map_back"][i] = smap.rotation
            rec["map_scale"][i] = smap.scale
            rec["texel_a"][i] = smap.texel_a
            rec["texel_b"][i] = smap.texel_b
            rec["map_mode"][i] = smap.mode
            rec["map_resolution"][i] = smap.resolution
        return rec

    def _region_records(self, eye: np.ndarray) -> np.ndarray:
        rec = np.zeros(max(len(self.regions), 1), REGION_RECORD_DTYPE)
        for i, (region, (first, count)) in enumerate(
            zip(self.regions, self._plane_ranges, strict=True)
        ):
            rec["lo"][i] = region.lo - eye
            rec["hi"][i] = region.hi - eye
            rec["kind"][i] = region.kind
            rec["radius"][i] = region.radius
            rec["sigma_t"][i] = region.sigma_t
            rec["plane_first"][i] = first
            rec["plane_count"][i] = count
        return rec

    def _set_pixel_rays(
        self, program: moderngl.Program, camera: PinholeCamera, jitter: tuple[float, float]
    ) -> None:
        # The same pixel rays as camera.pixel_directions (and passes/beams.glsl).
        for name, value in pixel_ray_uniforms(camera, jitter).items():
            set_uniform(program, name, value)

    def execute(
        self,
        camera: PinholeCamera,
        jitter: tuple[float, float],
        camera_textures: CameraTextures,
        near: float,
        far: float,
    ) -> None:
        """Render `distance` and `radiance` for this pass's pixel rays (`draw_visibility`,
        then `shade`); camera_textures must hold this pass's camera optical-depth layers."""
        self.draw_visibility(camera, jitter, near, far)
        self.shade(camera, jitter, camera_textures)

    def draw_visibility(
        self, camera: PinholeCamera, jitter: tuple[float, float], near: float, far: float
    ) -> None:
        """Render `distance` (and the seen triangle) for this pass's pixel rays; near and far
        are the projection's clip planes [m]."""
        assert (camera.width, camera.height) == self.size, "the film size is fixed"
        eye = np.asarray(camera.position, float)
        self._upload_positions(eye)
        ctx = self.ctx

        # Visibility: depth-tested, two-sided, linear depth (see passes/surfaces.glsl).
        vis = self.visibility_program
        vis["u_camera_to_clip"].write(
            mat4_bytes(camera.world_to_clip_camera_relative(near, far, jitter))
        )
        depth_range = float(np.linalg.norm(self._geometry_corners - eye, axis=1).max())
        vis["u_depth_range"].value = depth_range * 1.01 + 1e-6 * max(self.prepared.extent, 1e-6)
        self._set_pixel_rays(vis, camera, jitter)
        self.visibility_fbo.use()
        self.visibility_fbo.clear(FAR, FAR, FAR, FAR, depth=1.0)
        ctx.disable(moderngl.CULL_FACE | moderngl.BLEND)
        ctx.enable(moderngl.DEPTH_TEST)
        ctx.depth_func = "<"
        if self.visibility_vao is not None:
            self.triangle_records.bind_to_storage_buffer(TRIANGLE_BINDING)
            self.visibility_vao.render(moderngl.TRIANGLES)
        ctx.disable(moderngl.DEPTH_TEST)

    def shade(
        self, camera: PinholeCamera, jitter: tuple[float, float], camera_textures: CameraTextures
    ) -> None:
        """Render `radiance` at the surfaces `draw_visibility` found this pass; camera_textures
        must hold this pass's camera optical-depth layers (with the same jitter)."""
        eye = np.asarray(camera.position, float)
        # Deferred shading of the seen diffuse surfaces.
        self.radiance_fbo.use()
        self.radiance_fbo.clear(0.0, 0.0, 0.0, 0.0)
        if not self.supported or self.triangle_count == 0:
            return
        shade = self.shade_program
        self._set_pixel_rays(shade, camera, jitter)
        set_uniform(shade, "u_triangle_count", float(self.triangle_count))
        set_uniform(shade, "u_ray_epsilon", float(self.prepared.ray_epsilon))
        set_uniform(shade, "u_layers", camera_textures.layers)
        set_uniform(shade, "u_camera_depth", CAMERA_DEPTH_UNIT)
        cube = cube_basis()
        write_uniform(shade, "u_cube_right", cube[:, 0])
        write_uniform(shade, "u_cube_up", cube[:, 1])
        write_uniform(shade, "u_cube_back", cube[:, 2])
        self.light_block.write(self._light_records(eye).tobytes())
        self.light_block.bind_to_uniform_block(LIGHT_BINDING)
        if self.regions:
            self.region_block.write(self._region_records(eye).tobytes())
            self.region_block.bind_to_uniform_block(REGION_BINDING)
            self.planes.bind_to_storage_buffer(PLANE_BINDING)
        self.triangle_records.bind_to_storage_buffer(TRIANGLE_BINDING)
        # The eye-relative corners, for the barycentric weights of the shading normal.
        assert self.positions is not None, "draw_visibility uploads them"
        self.positions.bind_to_storage_buffer(VERTEX_BINDING)
        self.distance.use(DISTANCE_UNIT)
        self.triangle_index.use(TRIANGLE_UNIT)
        camera_textures.bind_depth(CAMERA_DEPTH_UNIT)
        for i, smap in enumerate(self.shadow_maps):
            smap.texture.use(SHADOW_UNIT + i)
        if self.grid is not None:
            for name, value in self.grid.uniforms(eye).items():
                set_uniform(shade, name, value)
            set_uniform(shade, "u_grid_depth", GRID_DEPTH_UNIT)
            for name, value in self.grid.light_map_uniforms().items():
                set_uniform(shade, name, value)
            self.grid.bind_camera_map(GRID_DEPTH_UNIT)
            self.grid.bind_light_maps(SHADOW_UNIT + max(self.prepared.lights.count, 1))
        self.shade_vao.render(moderngl.TRIANGLES, vertices=3)

    def read_distance(self) -> np.ndarray:
        """`distance` as (H, W) float32, row 0 at the top of the picture."""
        width, height = self.size
        data = np.frombuffer(self.distance.read(), np.float32).reshape(height, width)
        return to_gl_rows(data)

    def read_radiance(self) -> np.ndarray:
        """`radiance` as (H, W, 4) float32, row 0 at the top of the picture."""
        width, height = self.size
        data = np.frombuffer(self.radiance.read(), np.float32).reshape(height, width, 4)
        return to_gl_rows(data)

    def release(self) -> None:
        self.ctx.detect_framebuffer(0).use()  # never release the bound framebuffer
        for smap in self.shadow_maps:
            smap.release()
        self.shadow_maps = ()
        for obj in (
            self.visibility_vao,
            self.positions,
            self.shade_vao,
            self.visibility_fbo,
            self.radiance_fbo,
            self._depth,
            self.distance,
            self.triangle_index,
            self.radiance,
            self.triangle_records,
            self.planes,
            self.light_block,
            self.region_block,
        ):
            if obj is not None:
                obj.release()
        self.visibility_vao = self.positions = None
