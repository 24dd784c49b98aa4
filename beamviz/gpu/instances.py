"""A per-instance vertex buffer reused from pass to pass (the splat passes' photon data), and
the draw the three splat passes share (beams, photon points, surface photons).

Each pass uploads a different number of records (beams or photon points). Allocating a
buffer and a vertex array per pass would cost a driver round trip and fragment GPU memory,
so the buffer only grows, by doubling, when a pass needs more than it holds; otherwise the
records are written into the existing one.
"""

from __future__ import annotations

from collections.abc import Callable

import moderngl
import numpy as np

from beamviz.gpu.camera_uniforms import pixel_ray_uniforms
from beamviz.gpu.targets import PassTarget, mat4_bytes
from beamviz.scene.camera import PinholeCamera

INITIAL_CAPACITY = 4096  # records; the buffer doubles when a pass needs more


class InstanceBuffer:
    """Owns one instance buffer and a vertex array on it per program that draws it.

    dtype : the record layout (beamviz.gpu.layouts); content : (program, buffer) -> the
    moderngl vertex-array content tuple of that layout (e.g. `beam_vertex_content`).
    `program` is the default one; `programs` are further variants that draw the same
    records (e.g. the beam pass's near-parallel draw), each with its own vertex array since
    a variant may drop attributes.
    """

    def __init__(self, ctx: moderngl.Context, program: moderngl.Program, dtype: np.dtype,
                 content: Callable[[moderngl.Program, moderngl.Buffer], tuple], *,
                 programs: tuple[moderngl.Program, ...] = ()) -> None:
        self.ctx = ctx
        self.program = program
        self.programs = (program, *(p for p in programs if p is not program))
        self.dtype = dtype
        self.content = content
        self.capacity = 0
        self.count = 0
        self.reallocations = 0
        self.buffer: moderngl.Buffer | None = None
        self.vao: moderngl.VertexArray | None = None  # the default program's
        self.vaos: dict[int, moderngl.VertexArray] = {}  # by program.glo

    def upload(self, instances: np.ndarray) -> None:
        """Write this pass's records, growing (by doubling) only when they do not fit."""
        assert instances.dtype == self.dtype, (instances.dtype, self.dtype)
        self.count = len(instances)
        if self.count > self.capacity or self.buffer is None:
            self.capacity = max(INITIAL_CAPACITY, self.capacity)
            while self.capacity < self.count:
                self.capacity *= 2
            self._release_buffers()
            self.buffer = self.ctx.buffer(reserve=self.capacity * self.dtype.itemsize)
            self.vaos = {p.glo: self.ctx.vertex_array(p, [self.content(p, self.buffer)])
                         for p in self.programs}
            self.vao = self.vaos[self.program.glo]
            self.reallocations += 1
        if self.count:
            self.buffer.write(instances.tobytes())

    def splat(self, target: PassTarget, camera: PinholeCamera, jitter: tuple[float, float],
              near: float, far: float, *, radius: float, layers: int,
              uniforms: dict[str, object], program: moderngl.Program | None = None) -> None:
        """Draw each record as one camera-facing quad (a 4-vertex strip) additively into
        `target` with `program` (default the buffer's; else one of its `programs`), no depth
        test (occlusion is the fragment's distance test). Sets what every splat program
        reads (pixel rays, the eye-relative clip transform, the radius, the pixel angle, the
        camera's optical-depth layers) and then `uniforms`; a uniform a program variant does
        not read is skipped (the driver drops it)."""
        if not self.count or self.vao is None:
            return
        program = self.program if program is None else program
        vao = self.vaos[program.glo]
        program["u_camera_to_clip"].write(mat4_bytes(
            camera.world_to_clip_camera_relative(near, far, jitter)))
        values = {**pixel_ray_uniforms(camera, jitter), "u_radius": radius,
                  "u_pixel_angle": 2.0 * camera.tan_half_fov / camera.height,
                  "u_layers": layers, **uniforms}
        for name, value in values.items():
            uniform = program.get(name, None)
            if uniform is not None:
                uniform.value = value
        target.fbo.use()
        self.ctx.disable(moderngl.DEPTH_TEST | moderngl.CULL_FACE)
        self.ctx.enable(moderngl.BLEND)
        self.ctx.blend_func = moderngl.ONE, moderngl.ONE
        self.ctx.blend_equation = moderngl.FUNC_ADD
        vao.render(moderngl.TRIANGLE_STRIP, vertices=4, instances=self.count)
        self.ctx.disable(moderngl.BLEND)

    def _release_buffers(self) -> None:
        for vao in self.vaos.values():
            vao.release()
        if self.buffer is not None:
            self.buffer.release()
        self.vaos = {}
        self.vao = self.buffer = None

    def release(self) -> None:
        self._release_buffers()


class SplatPass:
    """What the three splat passes share: their program's instance buffer (`instances`,
    made by the subclass), its record count and reallocations, upload and release."""

    instances: InstanceBuffer

    @property
    def count(self) -> int:
        return self.instances.count

    @property
    def reallocations(self) -> int:
        return self.instances.reallocations

    def upload(self, instances: np.ndarray) -> None:
        """Write this pass's records (beamviz.gpu.layouts), growing the buffer only when they
        do not fit."""
        self.instances.upload(instances)

    def release(self) -> None:
        self.instances.release()

