"""GPU resources of the grid medium: its density as a 3D texture (uploaded once) and the
pass's deep shadow map (uploaded every pass). One grid medium per scene on the GPU: GLSL
cannot index sampler arrays with a per-beam value."""

from __future__ import annotations

import moderngl
import numpy as np

from beamviz.hetero.dsm import ShadowMapPass
from beamviz.hetero.light_maps import MODE_POINT, LightMap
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
        self.map: ShadowMapPass | None = None
        self.light_textures: list[moderngl.Texture3D] = []
        self.light_maps: tuple[LightMap, ...] = ()

    def upload(self, shadow_map: ShadowMapPass) -> None:
        tau = np.ascontiguousarray(shadow_map.tau[:, ::-1], np.float32)  # rows bottom-first
        size = (tau.shape[2], tau.shape[1], tau.shape[0])
        if self.depth is None or self.depth.size != size:
            if self.depth is not None:
                self.depth.release()
            self.depth = self.ctx.texture3d(size, 1, dtype="f4")
            self.depth.filter = (moderngl.LINEAR, moderngl.LINEAR)
            self.depth.repeat_x = self.depth.repeat_y = self.depth.repeat_z = False
        self.depth.write(tau.tobytes())
        self.map = shadow_map

    def upload_light_maps(self, maps: tuple[LightMap, ...]) -> None:
        """This pass's light-space maps (one per light), for the surfaces' light legs."""
        for i, light_map in enumerate(maps):
            tau = np.ascontiguousarray(light_map.tau, np.float32)  # (S + 1, V, U): x fastest
            size = (tau.shape[2], tau.shape[1], tau.shape[0])
            if i >= len(self.light_textures) or self.light_textures[i].size != size:
                texture = self.ctx.texture3d(size, 1, dtype="f4")
                texture.filter = (moderngl.LINEAR, moderngl.LINEAR)
                texture.repeat_x = light_map.mode == MODE_POINT  # longitude wraps around
                texture.repeat_y = texture.repeat_z = False
                if i < len(self.light_textures):
                    self.light_textures[i].release()
                    self.light_textures[i] = texture
                else:
                    self.light_textures.append(texture)
            self.light_textures[i].write(tau.tobytes())
        self.light_maps = maps

    def light_map_uniforms(self) -> dict:
        """Per-light uniform arrays (moderngl takes a one-element array as a plain value)."""
        maps = self.light_maps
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
        assert self.map is not None, "upload() a shadow map first"
        return {
            "u_grid_min": tuple(self.grid_min - eye),
            "u_grid_size": tuple(self.grid_size),
            "u_grid_far": self.map.far,
            "u_grid_jitter": self.map.node_jitter,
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
