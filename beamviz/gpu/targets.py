"""Render targets and per-pass camera textures.

`PassTarget` is the RGBA32F image one pass is splatted into (cleared every pass; the float64
running sum lives on the CPU, so thousands of passes lose no low bits). `CameraTextures`
holds what the beam fragments need from the camera rays: the distance to the first visible
surface and the optical depth at each medium boundary along the ray, and, for the
point-data estimate, which of the ray's intervals lie in a scattering medium. Where every
pixel ray meets at most one interval of nonzero σt (`single_interval_sigma_t`), the beam
pass reads instead one texel per pixel: the surface distance and that interval.
"""

from __future__ import annotations

import moderngl
import numpy as np

from beamviz.tracing import FAR, Walk


def mat4_bytes(matrix: np.ndarray) -> bytes:
    """The one place a matrix is transposed: numpy's row-major (column-vector convention)
    4×4 becomes GLSL's column-major float32 bytes."""
    return np.ascontiguousarray(np.asarray(matrix, np.float64).T, np.float32).tobytes()


def to_gl_rows(image: np.ndarray) -> np.ndarray:
    """Image rows top-first (beamviz convention) <-> GL texture rows bottom-first."""
    return np.ascontiguousarray(image[::-1])


class PassTarget:
    """An RGBA32F colour target of the film size."""

    def __init__(self, ctx: moderngl.Context, width: int, height: int) -> None:
        self.ctx = ctx
        self.size = (width, height)
        self.texture = ctx.texture((width, height), 4, dtype="f4")
        self.fbo = ctx.framebuffer(color_attachments=[self.texture])

    def clear(self) -> None:
        self.fbo.use()
        self.fbo.clear(0.0, 0.0, 0.0, 0.0)

    def read(self) -> np.ndarray:
        """(H, W, 4) float32, row 0 at the top of the picture."""
        width, height = self.size
        data = np.frombuffer(self.fbo.read(components=4, dtype="f4"), np.float32)
        return to_gl_rows(data.reshape(height, width, 4))

    def release(self) -> None:
        self.ctx.detect_framebuffer(0).use()  # never release the bound framebuffer
        self.fbo.release()
        self.texture.release()


class CameraTextures:
    """Surface distance (R32F) and optical-depth layers (RGBA32F array) of the pixel rays,
    optionally their scattering flags (R32F array, one layer per interval), and optionally
    `interval` (RGBA32F: s, t_in, t_out, 0 per pixel; `camera_interval`)."""

    def __init__(self, ctx: moderngl.Context, width: int, height: int) -> None:
        self.ctx = ctx
        self.size = (width, height)
        self.surface_distance = ctx.texture((width, height), 1, dtype="f4")
        self.surface_distance.filter = (moderngl.NEAREST, moderngl.NEAREST)
        self.depth_layers: moderngl.TextureArray | None = None
        self.scatter_layers: moderngl.TextureArray | None = None
        self.interval: moderngl.Texture | None = None
        self.layers = 0

    def upload(self, walk: Walk, sigma_t: np.ndarray,
               scatters: np.ndarray | None = None, *, interval: bool = False) -> None:
        """Upload this pass's camera walk; σt (M, 3) per medium. With `scatters` ((M,) bool:
        the medium scatters, `MediaTable.scatters`) also the scattering flag of every
        interval, layer k = 1 where t_k ≤ t < t_(k+1) lies in a scattering medium (read by
        common/camera_depth.glsl `camera_scatters`); with `interval` also the texel of
        `camera_interval`."""
        width, height = self.size
        distance = np.minimum(walk.end_t, FAR)
        self.surface_distance.write(
            to_gl_rows(distance.reshape(height, width).astype(np.float32)).tobytes())
        if interval:
            self.allocate_interval()
            self.interval.write(to_gl_rows(camera_interval(walk, sigma_t, distance).reshape(
                height, width, 4).astype(np.float32)).tobytes())
        # Only as many boundary layers as some pixel of this pass actually uses.
        used = np.flatnonzero(np.any(np.diff(walk.boundary_t, axis=1) > 0, axis=0))
        layers = int(used.max()) + 2 if len(used) else 1
        # τ at the first `layers` boundaries is a prefix sum over their intervals alone, so
        # the unused crossings need no (N, K, 3) temporaries (224 MB at 512² for K = 8).
        used_walk = Walk(walk.boundary_t[:, :layers], walk.medium[:, :layers - 1],
                         walk.end_t, walk.end_triangle)
        tau = used_walk.cumulative_depth(sigma_t)
        packed = np.concatenate([walk.boundary_t[:, :layers, None], tau], axis=2)
        packed = packed.reshape(height, width, layers, 4).transpose(2, 0, 1, 3)[:, ::-1]
        self._ensure_depth_layers(layers)
        self.depth_layers.write(np.ascontiguousarray(packed, np.float32).tobytes())
        if scatters is not None:
            self._upload_scatters(walk, scatters, layers)

    def allocate_layers(self, layers: int) -> None:
        """Depth and scattering layers for `layers` boundaries, written on the GPU
        (beamviz.gpu.passes.camera_media) instead of uploaded from a CPU walk."""
        self._ensure_depth_layers(layers)
        self._ensure_scatter_layers(layers)

    def allocate_interval(self) -> None:
        """The per-pixel interval texture (written by `upload` or on the GPU)."""
        if self.interval is None:
            width, height = self.size
            self.interval = self.ctx.texture((width, height), 4, dtype="f4")
            self.interval.filter = (moderngl.NEAREST, moderngl.NEAREST)

    def _ensure_depth_layers(self, layers: int) -> None:
        if self.depth_layers is None or self.layers != layers:
            if self.depth_layers is not None:
                self.depth_layers.release()
            self.depth_layers = self._array(layers, 4)
            self.layers = layers

    def _ensure_scatter_layers(self, layers: int) -> None:
        if self.scatter_layers is None or self.scatter_layers.size[2] != layers:
            if self.scatter_layers is not None:
                self.scatter_layers.release()
            self.scatter_layers = self._array(layers, 1)

    def _array(self, layers: int, components: int) -> moderngl.TextureArray:
        width, height = self.size
        array = self.ctx.texture_array((width, height, layers), components, dtype="f4")
        array.filter = (moderngl.NEAREST, moderngl.NEAREST)
        return array

    def _upload_scatters(self, walk: Walk, scatters: np.ndarray, layers: int) -> None:
        width, height = self.size
        table = np.concatenate([np.asarray(scatters, bool), [False]])  # row -1: vacuum
        flags = np.zeros((len(walk.end_t), layers), np.float32)
        flags[:, :layers - 1] = table[walk.medium[:, :layers - 1]]
        flags = flags.reshape(height, width, layers).transpose(2, 0, 1)[:, ::-1]
        self._ensure_scatter_layers(layers)
        self.scatter_layers.write(np.ascontiguousarray(flags).tobytes())

    def bind_depth(self, unit: int) -> None:
        assert self.depth_layers is not None, "upload() before bind_depth()"
        self.depth_layers.use(unit)

    def bind_scatters(self, unit: int) -> None:
        assert self.scatter_layers is not None, "upload(..., scatters) before bind_scatters()"
        self.scatter_layers.use(unit)

    def release(self) -> None:
        self.surface_distance.release()
        for texture in (self.depth_layers, self.scatter_layers, self.interval):
            if texture is not None:
                texture.release()


def camera_interval(walk: Walk, sigma_t: np.ndarray, distance: np.ndarray) -> np.ndarray:
    """(N, 4) per ray: (s, t_in, t_out, 0), its first run of intervals of nonzero σt ((M, 3)
    per medium) before the surface distance s, as passes/camera_layers.glsl writes it with
    CAMERA_INTERVAL; t_in = t_out = 0 where the ray has none."""
    table = np.concatenate([np.any(np.asarray(sigma_t) != 0, axis=1), [False]])  # -1: vacuum
    dense = table[walk.medium]
    first = np.argmax(dense, axis=1)
    rows = np.arange(len(first))
    found = dense[rows, first]
    after_run = ~dense & (np.arange(dense.shape[1])[None] > first[:, None])
    stop = np.where(after_run.any(axis=1), np.argmax(after_run, axis=1), dense.shape[1])
    out = np.zeros((len(first), 4))
    out[:, 0] = distance
    out[found, 1] = walk.boundary_t[rows, first][found]
    out[found, 2] = np.minimum(walk.boundary_t[rows, stop][found], distance[found])
    return out
