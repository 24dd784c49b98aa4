"""GPU resources of the grid medium: its density as a 3D texture (uploaded once) and the
pass's deep shadow map (uploaded every pass). One grid medium per scene on the GPU: GLSL
cannot index sampler arrays with a per-beam value."""

from __future__ import annotations

import moderngl
import numpy as np

from beamviz.hetero.dsm import ShadowMapPass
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
        if self.depth is not None:
            self.depth.release()
