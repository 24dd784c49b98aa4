"""This pass's deep shadow maps of the grid medium, marched on the GPU (passes/grid_maps.glsl):
the camera map that the beam and surface passes read for the camera leg (docs/theory.md
§5.2) and, where the GPU shades the surfaces, one light-space map per light for their light
legs.

The maps are those of the CPU's `hetero.dsm.build_map` and `hetero.light_maps.
build_light_maps`, which stay the reference: the same sizes, rays, jitter and marching
phase (drawn from the same streams in the same order), slices and midpoint rule. Only each
map's far distance, the farthest grid exit of its rays, comes back to the CPU (4 bytes a
map), because it sets the slices. Until this pass the maps were marched on the CPU, and
their cost grew with the passes as the texels shrink (BENCHMARKS.md "Grid maps on the GPU").
"""

from __future__ import annotations

from dataclasses import replace

import moderngl
import numpy as np

from beamviz.gpu.camera_uniforms import affine_ray_uniforms
from beamviz.gpu.grid import GridTextures
from beamviz.gpu.shaders import ShaderLibrary
from beamviz.hetero.depth_table import map_samples
from beamviz.hetero.dsm import map_resolution
from beamviz.hetero.light_maps import (
    MODE_DIRECTIONAL,
    MODE_POINT,
    MODE_SPOT,
    LightMapLayout,
    light_frame,
    light_map_texels,
    light_mode,
)
from beamviz.scene.camera import PinholeCamera
from beamviz.scene.prepare import PreparedScene

MAP_CAMERA = 3  # the camera map's MAP_MODE, next to the lights' MODE_* (passes/grid_maps.glsl)
EXIT_BINDING = 0
GROUP = 8  # compute work-group side (passes/grid_maps.glsl local_size)


def camera_map_rays(camera: PinholeCamera, texels: tuple[int, int],
                    jitter: tuple[float, float]) -> dict:
    """u_ray_base, u_ray_da, u_ray_db: the unnormalised direction of camera-map texel (a, b)
    (b from the top) as base + a da + b db. It is the pixel ray (`affine_ray_uniforms`,
    affine in the window position, lens included) at the texel's jittered centre, window
    x = (a + 0.5 + jx) W / Wd and y = H - (b + 0.5 + jy) H / Hd, as `build_map` places it."""
    u = affine_ray_uniforms(camera, (0.0, 0.0))
    base, dx, dy = (np.asarray(u[k], float) for k in ("u_ray_base", "u_ray_dx", "u_ray_dy"))
    wd, hd = texels
    da, db = (camera.width / wd) * dx, -(camera.height / hd) * dy
    base = base + camera.height * dy + (0.5 + jitter[0]) * da + (0.5 + jitter[1]) * db
    return {"u_ray_base": tuple(base), "u_ray_da": tuple(da), "u_ray_db": tuple(db)}


class GridMapPass:
    """Owns the exits buffer; the exit and march programs of each map kind come from the
    shader library (compiled on first use, cached there), so a scene compiles only the
    kinds its lights have."""

    def __init__(self, ctx: moderngl.Context, shaders: ShaderLibrary,
                 prepared: PreparedScene, grid: GridTextures) -> None:
        self.ctx = ctx
        self.shaders = shaders
        self.prepared = prepared
        self.grid = grid
        self.exits = ctx.buffer(reserve=4 * (1 + prepared.lights.count))

    def _program(self, mode: int, exit_pass: bool) -> moderngl.ComputeShader:
        defines = {"MAP_CAMERA": MAP_CAMERA, "MODE_POINT": MODE_POINT, "MODE_SPOT": MODE_SPOT,
                   "MODE_DIRECTIONAL": MODE_DIRECTIONAL, "EXIT_BINDING": EXIT_BINDING,
                   "MAP_MODE": mode}
        if exit_pass:
            defines["EXIT_PASS"] = None
        return self.shaders.compute(self.ctx, "passes/grid_maps.glsl", defines)

    def build(self, camera: PinholeCamera, *, base: int, slices: int, shrink: float,
              camera_rng: np.random.Generator,
              light_rng: np.random.Generator | None = None,
              max_texels: int | None = None) -> None:
        """March this pass's camera map (as `build_map` with `camera_rng`) and, given
        `light_rng`, the light maps (as `build_light_maps`) into `self.grid`."""
        media, lights = self.prepared.media, self.prepared.lights
        grid = self.grid
        wd, hd = map_resolution(camera, base, shrink)
        jitter = tuple(float(x) for x in camera_rng.random(2) - 0.5)
        maps = [(MAP_CAMERA, (wd, hd), np.asarray(camera.position, float),
                 camera_map_rays(camera, (wd, hd), jitter))]
        offsets = [float(camera_rng.random())]
        layouts = []
        if light_rng is not None:
            texels = light_map_texels(base, shrink, max_texels)
            for i in range(lights.count):
                # build_light_maps's draws: the jitter, then the marching phase.
                light_jitter = tuple(float(x) for x in light_rng.random(2) - 0.5)
                offsets.append(float(light_rng.random()))
                mode, scale = light_mode(lights, i)
                layout = LightMapLayout(mode, *light_frame(lights, i), scale, 0.0, light_jitter)
                layouts.append(layout)
                maps.append((mode, (texels, texels), np.asarray(lights.position[i], float),
                             {"u_jitter": layout.jitter, "u_axis": tuple(layout.axis),
                              "u_tangent": tuple(layout.tangent),
                              "u_bitangent": tuple(layout.bitangent), "u_scale": scale}))
        fars = self._far_distances(maps)
        sigma_t = float(media.sigma_t[grid.medium, 0])
        grid.density.use(0)
        for k, (spec, far, offset) in enumerate(zip(maps, fars, offsets, strict=True)):
            mode, size = spec[0], spec[1]
            samples = map_samples(media, far, slices, shrink)
            texture = (grid.camera_map_texture((*size, samples + 1)) if k == 0
                       else grid.light_map_texture(k - 1, (*size, samples + 1), mode))
            program = self._program(mode, exit_pass=False)
            self._set(program, spec, u_density=0, u_sigma_t=sigma_t,
                      u_step=far / samples, u_offset=offset, u_samples=samples)
            texture.bind_to_image(0, read=False, write=True)
            program.run(-(-size[0] // GROUP), -(-size[1] // GROUP))
        self.ctx.memory_barrier()
        grid.camera_far, grid.camera_jitter = fars[0], jitter
        grid.light_layouts = tuple(replace(layout, far=far)  # the far distances are now known
                                   for layout, far in zip(layouts, fars[1:], strict=True))

    def _far_distances(self, maps) -> list[float]:
        """Each map's farthest grid exit of its rays (one GPU pass each, one read back)."""
        self.exits.write(np.zeros(len(maps), np.uint32).tobytes())
        self.exits.bind_to_storage_buffer(EXIT_BINDING)
        for slot, (mode, size, _, _) in enumerate(maps):
            program = self._program(mode, exit_pass=True)
            self._set(program, maps[slot], u_slot=slot)
            program.run(-(-size[0] // GROUP), -(-size[1] // GROUP))
        self.ctx.memory_barrier()
        bits = np.frombuffer(self.exits.read(size=4 * len(maps)), np.uint32)
        return [float(x) for x in bits.view(np.float32)]

    def _set(self, program, map_spec, **values) -> None:
        _, size, origin, rays = map_spec
        grid = self.grid
        for name, value in {"u_texels": size, "u_origin": tuple(origin - grid.grid_min),
                            "u_grid_size": tuple(grid.grid_size), **rays, **values}.items():
            uniform = program.get(name, None)
            if uniform is not None:
                uniform.value = value

    def release(self) -> None:
        self.exits.release()
