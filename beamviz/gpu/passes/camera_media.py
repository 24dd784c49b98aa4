"""The camera rays' medium boundaries, found on the GPU (passes/camera_media.glsl and
passes/camera_layers.glsl).

The beam, point and surface passes read, per pixel, the boundaries the pixel ray crosses and
the optical depth at each (`CameraTextures`' layers). A CPU walk of every pixel ray through
the ray engine made them once per pass; this pass makes the same layers on the GPU from the
pass's own raster: the invisible medium-boundary triangles are drawn with the pass's
jittered (or lens) camera, each fragment records its crossing, and a compute step sorts
each pixel's crossings up to the first visible surface into the layers. Boxes, shapes and
meshes are all triangles here, so every scene the surface pass supports is covered; only
the σt of homogeneous media enters (grid media come from the deep shadow map, as on the
CPU path). Where the beam pass reads one interval per pixel instead of the layers
(gpu/medium_regions.py `single_interval_sigma_t`), the compute step also writes that texel.
"""

from __future__ import annotations

import moderngl
import numpy as np

from beamviz.gpu.camera_uniforms import pixel_ray_uniforms
from beamviz.gpu.shaders import ShaderLibrary
from beamviz.gpu.targets import CameraTextures, mat4_bytes
from beamviz.scene.camera import PinholeCamera
from beamviz.scene.prepare import NULL, VACUUM, PreparedScene
from beamviz.tracing import MAX_CROSSINGS

COUNT_BINDING, ENTRY_BINDING, SCATTER_BINDING = 0, 1, 2  # shader storage blocks
POSITION_LOCATION, NORMAL_LOCATION, SIGMA_LOCATION, SCATTER_LOCATION = 0, 1, 2, 3
DISTANCE_UNIT = 0
LAYERS = MAX_CROSSINGS + 2  # the origin, up to MAX_CROSSINGS boundaries, the surface
GROUP = 8  # compute work-group side (passes/camera_media.glsl local_size)


class CameraMediaPass:
    """Owns the boundary triangles' buffers, the per-pixel crossing lists and both programs."""

    def __init__(self, ctx: moderngl.Context, shaders: ShaderLibrary,
                 prepared: PreparedScene, *, interval: bool = False) -> None:
        """`interval`: also write `CameraTextures.interval` (passes/camera_layers.glsl
        CAMERA_INTERVAL)."""
        self.ctx = ctx
        self.interval = interval
        self.prepared = prepared
        cam = prepared.camera
        self.size = (cam.width, cam.height)
        defines = {"MAX_CROSSINGS": MAX_CROSSINGS, "LAYERS": LAYERS,
                   "COUNT_BINDING": COUNT_BINDING, "ENTRY_BINDING": ENTRY_BINDING,
                   "SCATTER_BINDING": SCATTER_BINDING, "POSITION_LOCATION": POSITION_LOCATION,
                   "NORMAL_LOCATION": NORMAL_LOCATION, "SIGMA_LOCATION": SIGMA_LOCATION,
                   "SCATTER_LOCATION": SCATTER_LOCATION}
        self.raster = shaders.program(ctx, "passes/camera_media.glsl", defines)
        self.layers_program = shaders.compute(
            ctx, "passes/camera_layers.glsl",
            {**defines, "CAMERA_INTERVAL": None} if interval else defines)
        surfaces, media = prepared.surfaces, prepared.media
        boundary = surfaces.kind[prepared.triangle_surface] == NULL
        self.triangles = prepared.triangles[boundary]
        surface = prepared.triangle_surface[boundary]
        sigma = np.concatenate([media.sigma_t_uniform, np.zeros((1, 3))])  # -1: vacuum
        scatters = np.concatenate([media.scatters, [False]]).astype(np.float64)
        back, front = surfaces.back_medium[surface], surfaces.front_medium[surface]
        # Per vertex: the triangle's normal and what crossing into its back side changes.
        self._constant = np.repeat(np.concatenate([
            prepared.triangle_normal[boundary], sigma[back] - sigma[front],
            (scatters[back] - scatters[front])[:, None]], axis=1), 3, axis=0)
        width, height = self.size
        pixels = width * height
        self.counts = ctx.buffer(reserve=4 * pixels)
        self.entries = ctx.buffer(reserve=16 * pixels * MAX_CROSSINGS)
        self.scatter_changes = ctx.buffer(reserve=4 * pixels * MAX_CROSSINGS)
        self.target = ctx.texture((width, height), 1, dtype="f1")  # the raster needs one
        self.fbo = ctx.framebuffer(color_attachments=[self.target])
        self.vertices: moderngl.Buffer | None = None
        self.vao: moderngl.VertexArray | None = None
        self._eye: np.ndarray | None = None

    def _upload(self, eye: np.ndarray) -> None:
        """The boundary triangles eye-relative (float64 subtraction, then float32)."""
        if self._eye is not None and np.array_equal(eye, self._eye):
            return
        self._release_vertices()
        if len(self.triangles):
            rel = (self.triangles - eye).reshape(-1, 3)
            data = np.ascontiguousarray(np.concatenate([rel, self._constant], axis=1),
                                        np.float32)
            self.vertices = self.ctx.buffer(data.tobytes())
            self.vao = self.ctx.vertex_array(self.raster, [
                (self.vertices, "3f 3f 3f 1f", "in_position", "in_normal",
                 "in_sigma_change", "in_scatter_change")])
        self._eye = eye.copy()

    def execute(self, camera: PinholeCamera, jitter: tuple[float, float],
                surface_distance: moderngl.Texture, textures: CameraTextures,
                near: float, far: float) -> None:
        """Write this pass's boundary layers (and scattering flags) into `textures`, for the
        pixel rays of `camera` with `jitter`, ending at `surface_distance` (R32F)."""
        prepared = self.prepared
        eye = np.asarray(camera.position, float)
        self._upload(eye)
        start = (prepared.camera_medium if camera is prepared.camera
                 else int(prepared.medium_at(eye[None])[0]))  # a lens point's medium
        textures.allocate_layers(LAYERS)
        if self.interval:
            textures.allocate_interval()
        self.counts.clear()
        if self.vao is not None:
            program = self.raster
            program["u_camera_to_clip"].write(
                mat4_bytes(camera.world_to_clip_camera_relative(near, far, jitter)))
            for name, value in pixel_ray_uniforms(camera, jitter).items():
                uniform = program.get(name, None)
                if uniform is not None:
                    uniform.value = value
            self.counts.bind_to_storage_buffer(COUNT_BINDING)
            self.entries.bind_to_storage_buffer(ENTRY_BINDING)
            self.scatter_changes.bind_to_storage_buffer(SCATTER_BINDING)
            self.fbo.use()
            self.ctx.disable(moderngl.DEPTH_TEST | moderngl.CULL_FACE | moderngl.BLEND)
            self.vao.render(moderngl.TRIANGLES)
            self.ctx.memory_barrier()
        media = prepared.media
        compute = self.layers_program
        width, height = self.size
        compute["u_film"].value = (width, height)
        compute["u_camera_sigma_t"].value = tuple(
            media.sigma_t_uniform[start] if start != VACUUM else np.zeros(3))
        compute["u_camera_scatters"].value = float(start != VACUUM and media.scatters[start])
        compute["u_surface_distance"].value = DISTANCE_UNIT
        surface_distance.use(DISTANCE_UNIT)
        self.counts.bind_to_storage_buffer(COUNT_BINDING)
        self.entries.bind_to_storage_buffer(ENTRY_BINDING)
        self.scatter_changes.bind_to_storage_buffer(SCATTER_BINDING)
        textures.depth_layers.bind_to_image(0, read=False, write=True)
        textures.scatter_layers.bind_to_image(1, read=False, write=True)
        if self.interval:
            textures.interval.bind_to_image(2, read=False, write=True)
        compute.run(-(-width // GROUP), -(-height // GROUP))
        self.ctx.memory_barrier()

    def _release_vertices(self) -> None:
        if self.vao is not None:
            self.vao.release()
        if self.vertices is not None:
            self.vertices.release()
        self.vao = self.vertices = None

    def release(self) -> None:
        self._release_vertices()
        for resource in (self.counts, self.entries, self.scatter_changes, self.fbo,
                         self.target):
            resource.release()
