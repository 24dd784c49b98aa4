"""GPU vs the CPU reference in a grid medium: the GPU reads the grid's optical depth from a
low-resolution progressive deep shadow map, so it differs from the per-pixel ray-marched
reference; the difference must fall as passes accumulate and as the map's resolution grows.

Measured on llvmpipe (24×24 film, 1500 paths/pass, the same beams on both backends),
relative RMSE against the CPU from 2 to 12 passes: 7.6 % → 3.7 % with a 6-texel map,
4.0 % → 0.77 % with a full-resolution (24-texel) map.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from beamviz.render import Renderer
from beamviz.render_cpu import CpuBackend
from beamviz.render_gpu import GpuBackend
from beamviz.scene.prepare import prepare
from tests.hetero_scenes import smoke_scene


def _rel(a, b):
    return float(np.sqrt(np.mean((a - b) ** 2)) / np.sqrt(np.mean(b**2)))


def test_gpu_deep_shadow_map_converges_to_the_cpu_reference(gpu_ctx, tmp_path):
    scene = smoke_scene(tmp_path, beams_per_pass=1500, max_bounces=2)
    prepared = prepare(scene)
    cpu = Renderer(prepared, CpuBackend(prepared))
    cpu.run(2)
    cpu_early = cpu.image
    cpu.run(12)
    errors = {}
    for resolution in (6, 24):
        p = prepare(replace(scene, render=replace(scene.render, dsm_resolution=resolution,
                                                  dsm_slices=4 * resolution)))
        gpu = Renderer(p, GpuBackend(p, gpu_ctx))
        try:
            gpu.run(2)
            early = _rel(gpu.image, cpu_early)
            gpu.run(12)
            errors[resolution] = (early, _rel(gpu.image, cpu.image))
            assert gpu.counters.values["Deep shadow maps/built"] == 12
            assert np.all(np.isfinite(gpu.image)) and np.all(gpu.image >= 0)
        finally:
            gpu.close()
    for early, late in errors.values():
        assert late < 0.8 * early, errors
    assert errors[24][1] < errors[6][1], errors
    assert errors[24][1] < 0.02, errors
