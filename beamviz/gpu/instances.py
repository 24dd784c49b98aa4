"""A per-instance vertex buffer reused from pass to pass (the splat passes' photon data).

Each pass uploads a different number of records (beams or photon points). Allocating a
buffer and a vertex array per pass would cost a driver round trip and fragment GPU memory,
so the buffer only grows, by doubling, when a pass needs more than it holds; otherwise the
records are written into the existing one.
"""

from __future__ import annotations

from collections.abc import Callable

import moderngl
import numpy as np

INITIAL_CAPACITY = 4096  # records; the buffer doubles when a pass needs more


class InstanceBuffer:
    """Owns one program's instance buffer and vertex array.

    dtype : the record layout (beamviz.gpu.layouts); content : (program, buffer) -> the
    moderngl vertex-array content tuple of that layout (e.g. `beam_vertex_content`).
    """

    def __init__(self, ctx: moderngl.Context, program: moderngl.Program, dtype: np.dtype,
                 content: Callable[[moderngl.Program, moderngl.Buffer], tuple]) -> None:
        self.ctx = ctx
        self.program = program
        self.dtype = dtype
        self.content = content
        self.capacity = 0
        self.count = 0
        self.reallocations = 0
        self.buffer: moderngl.Buffer | None = None
        self.vao: moderngl.VertexArray | None = None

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
            self.vao = self.ctx.vertex_array(self.program,
                                             [self.content(self.program, self.buffer)])
            self.reallocations += 1
        if self.count:
            self.buffer.write(instances.tobytes())

    def render(self, mode: int, vertices: int) -> None:
        """Draw `vertices` vertices per uploaded record (nothing when there are none)."""
        if self.count and self.vao is not None:
            self.vao.render(mode, vertices=vertices, instances=self.count)

    def _release_buffers(self) -> None:
        if self.vao is not None:
            self.vao.release()
        if self.buffer is not None:
            self.buffer.release()
        self.vao = self.buffer = None

    def release(self) -> None:
        self._release_buffers()
