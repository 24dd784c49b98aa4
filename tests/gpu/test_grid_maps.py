"""The grid medium's deep shadow maps marched on the GPU (gpu/passes/grid_maps.py) against the
CPU's `build_map` and `build_light_maps`, which tabulate the same rays in float64 with numpy:
the same sizes, far distances, jitter and slices, and τ at every texel and slice to float32
precision (the GPU's density lookups filter in float32)."""

from __future__ import annotations

import copy
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from beamviz.gpu.grid import GridTextures
from beamviz.gpu.passes.grid_maps import GridMapPass
from beamviz.gpu.shaders import ShaderLibrary
from beamviz.hetero.dsm import build_map
from beamviz.hetero.light_maps import build_light_maps
from beamviz.render import pass_camera
from beamviz.scene.load import load_scene, scene_from_dict
from beamviz.scene.prepare import prepare
from tests.hetero_scenes import BASE

ROOT = Path(__file__).resolve().parents[2]
TOLERANCE = 2e-5  # of the map's largest τ: float32 sums of float32 lookups


def _smoke(folder: Path, lights, **camera):
    data = copy.deepcopy(BASE)
    data["film"] = {"width": 40, "height": 30}
    data["camera"].update(camera)
    data["light"] = lights
    data["medium"][0].update(type="grid", sigma_a=[0.5, 0.5, 0.5], sigma_s=[2.5, 2.5, 2.5],
                             noise={"seed": 3, "resolution": [12, 16, 10], "frequency": 3.0})
    return scene_from_dict(data, base_dir=folder)


POINT = {"type": "point", "position": [0.3, 0.9, 0.2], "power": [10.0, 10.0, 10.0]}
SPOT = {"type": "spot", "position": [0.2, 2.6, 0.2], "direction": [-0.1, -1.0, -0.1],
        "cone_angle": 25, "power": [10.0, 10.0, 10.0]}
SUN = {"type": "directional", "direction": [0.3, -1.0, 0.2], "irradiance": [2.0, 2.0, 2.0],
       "aperture": {"center": [0.0, 3.0, 0.0], "radius": 1.6}}
CASES = {
    "bundled smoke_shaft": lambda folder: _film(load_scene(ROOT / "scenes" / "smoke_shaft.toml")),
    "point and directional lights": lambda folder: _smoke(folder, [POINT, SUN]),
    "spot light, camera inside the grid": lambda folder: _smoke(folder, [SPOT],
                                                               position=[0.1, 0.7, 0.4]),
    "thin lens": lambda folder: _smoke(folder, [SPOT], lens_radius=0.2, focus_distance=3.0),
}


def _film(scene):
    return replace(scene, film=replace(scene.film, width=40, height=30))


def _read(texture, size):
    w, h, d = size
    return np.frombuffer(texture.read(), np.float32).reshape(d, h, w)


@pytest.mark.parametrize("shrink", [1.0, 0.55])
@pytest.mark.parametrize("case", list(CASES))
def test_gpu_grid_maps_are_the_cpu_maps(gpu_ctx, tmp_path, case, shrink):
    prepared = prepare(CASES[case](tmp_path))
    camera = pass_camera(prepared, 3)
    media, lights = prepared.media, prepared.lights
    grid = GridTextures(gpu_ctx, prepared)
    maps = GridMapPass(gpu_ctx, ShaderLibrary(), prepared, grid)
    try:
        maps.build(camera, base=8, slices=12, shrink=shrink,
                   camera_rng=np.random.default_rng(5), light_rng=np.random.default_rng(6),
                   max_texels=16)
        cpu = build_map(media, camera, base=8, slices=12, shrink=shrink,
                        rng=np.random.default_rng(5))
        cpu_lights = build_light_maps(media, lights, base=8, slices=12, shrink=shrink,
                                      rng=np.random.default_rng(6), max_texels=16)
        assert grid.camera_far == pytest.approx(cpu.far, rel=1e-6)
        assert grid.camera_jitter == cpu.node_jitter
        assert grid.depth.size == (cpu.size[0], cpu.size[1], cpu.tau.shape[0])
        gpu_tau = _read(grid.depth, grid.depth.size)[:, ::-1]  # stored rows bottom-first
        assert cpu.tau.max() > 0.1, "the camera map sees too little smoke"
        np.testing.assert_allclose(gpu_tau, cpu.tau, rtol=0, atol=TOLERANCE * cpu.tau.max())
        assert len(grid.light_layouts) == lights.count == len(cpu_lights)
        for layout, texture, light_map in zip(grid.light_layouts, grid.light_textures,
                                              cpu_lights, strict=True):
            expected = light_map.layout
            assert (layout.mode, layout.scale, layout.jitter) == (
                expected.mode, expected.scale, expected.jitter)
            assert layout.far == pytest.approx(expected.far, rel=1e-6)
            assert texture.size[::-1] == light_map.tau.shape
            assert light_map.tau.max() > 0.1, "a light map sees too little smoke"
            np.testing.assert_allclose(_read(texture, texture.size), light_map.tau, rtol=0,
                                       atol=TOLERANCE * light_map.tau.max())
    finally:
        maps.release()
        grid.release()
