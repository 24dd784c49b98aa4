"""GPU resources of the grid medium: its density as a 3D texture (uploaded once) and the
pass's deep shadow maps, the camera's and one per light (marched on the GPU every pass by
gpu/passes/grid_maps.py into the textures held here). One grid medium per scene on the
GPU: GLSL cannot index sampler arrays with a per-beam value."""

from __future__ import annotations

import moderngl
import numpy as np

from beamviz.hetero.light_maps import MODE_POINT, LightMapLayout
from beamviz.scene.prepare import PreparedScene


class GridUnsupportedError(RuntimeError):
    """The scene has more grid media than the GPU backend handles."""


class GridTextures:
    def __init__(self, ctx: moderngl.Context, prepared: PreparedScene) -> None:
        media = prepared.media
        grids = np.flatnonzero(media.heterogeneous)
        if len(grids) > 1:
            names = ", ".join(media.names[i] for i in grids)
            raise GridUnsupportedError(f"{prepared.scene.source}: the GPU backend renders one "
                                       f"grid medium, the scene has {len(grids)} ({names}); "
                                       "use --backend cpu")
        self.ctx = ctx
        self.medium = int(grids[0])
        grid = media.grids[self.medium]
        assert grid is not None
        # numpy (nx, ny, nz) -> GL texel order x fastest.
        data = np.ascontiguousarray(grid.transpose(2, 1, 0), np.float32)
        self.density = ctx.texture3d(grid.shape, 1, data.tobytes(), dtype="f4")
        self.density.filter = (moderngl.LINEAR, moderngl.LINEAR)
        self.density.repeat_x = self.density.repeat_y = self.density.repeat_z = False
        self.grid_min = media.grid_min[self.medium]
        self.grid_size = media.grid_max[self.medium] - self.grid_min
        self.depth: moderngl.Texture3D | None = None
        self.camera_far: float | None = None  # this pass's camera map: its far distance, m
        self.camera_jitter = (0.0, 0.0)       # and its rays' offset in texels
        self.light_textures: list[moderngl.Texture3D] = []
        self.light_layouts: tuple[LightMapLayout, ...] = ()

    def camera_map_texture(self, size: tuple[int, int, int]) -> moderngl.Texture3D:
        """The camera map's texture, (Wd, Hd, S + 1), rows bottom-first; remade when the
        size changes."""
        if self.depth is None or self.depth.size != size:
            if self.depth is not None:
                self.depth.release()
            self.depth = self._map_texture(size, wrap_x=False)
        return self.depth

    def light_map_texture(self, i: int, size: tuple[int, int, int],
                          mode: int) -> moderngl.Texture3D:
        """Light i's map texture, (U, V, S + 1); a point light's longitude wraps around."""
        if i < len(self.light_textures) and self.light_textures[i].size == size:
            return self.light_textures[i]
        texture = self._map_texture(size, wrap_x=mode == MODE_POINT)
        if i < len(self.light_textures):
            self.light_textures[i].release()
            self.light_textures[i] = texture
        else:
            self.light_textures.append(texture)
        return texture

    def _map_texture(self, size: tuple[int, int, int], *, wrap_x: bool) -> moderngl.Texture3D:
        texture = self.ctx.texture3d(size, 1, dtype="f4")
        texture.filter = (moderngl.LINEAR, moderngl.LINEAR)
        texture.repeat_x = wrap_x
        texture.repeat_y = texture.repeat_z = False
        return texture

    def light_map_uniforms(self) -> dict:
        """Per-light uniform arrays (moderngl takes a one-element array as a plain value)."""
        maps = self.light_layouts
        arrays = {
            "u_light_mode": [m.mode for m in maps],
            "u_light_axis": [tuple(m.axis) for m in maps],
            "u_light_tangent": [tuple(m.tangent) for m in maps],
            "u_light_bitangent": [tuple(m.bitangent) for m in maps],
            "u_light_scale": [m.scale for m in maps],
            "u_light_far": [m.far for m in maps],
            "u_light_jitter": [m.jitter for m in maps],
        }
        return {k: v[0] if len(v) == 1 else v for k, v in arrays.items()}

    def bind_camera_map(self, unit: int) -> None:
        assert self.depth is not None
        self.depth.use(unit)

    def bind_light_maps(self, first_unit: int) -> None:
        for i, texture in enumerate(self.light_textures):
            texture.use(first_unit + i)

    def uniforms(self, eye: np.ndarray) -> dict:
        assert self.camera_far is not None, "build this pass's camera map first"
        return {
            "u_grid_min": tuple(self.grid_min - eye),
            "u_grid_size": tuple(self.grid_size),
            "u_grid_far": self.camera_far,
            "u_grid_jitter": self.camera_jitter,
        }

    def bind(self, density_unit: int, depth_unit: int) -> None:
        assert self.depth is not None
        self.density.use(density_unit)
        self.depth.use(depth_unit)

    def release(self) -> None:
        self.density.release()
        for texture in self.light_textures:
            texture.release()
        if self.depth is not None:
            self.depth.release()
