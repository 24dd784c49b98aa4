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

from beamviz.accuracy.metrics import rel_rmse
from beamviz.render import Renderer
from beamviz.render_cpu import CpuBackend
from beamviz.render_gpu import GpuBackend
from beamviz.scene.prepare import prepare
from tests.hetero_scenes import smoke_scene


def _errors_against_cpu(gpu_ctx, scene, check_backend=None):
    """{map texels: (relative RMSE after 2 passes, after 14)} of the GPU against the CPU
    reference with the same seed (so the same beams), for 6- and 24-texel maps."""
    prepared = prepare(scene)
    cpu = Renderer(prepared, CpuBackend(prepared))
    cpu.run(2)
    cpu_early = cpu.image
    cpu.run(12)
    assert cpu.image.max() > 0
    errors = {}
    for resolution in (6, 24):
        p = prepare(replace(scene, render=replace(scene.render, dsm_resolution=resolution,
                                                  dsm_slices=4 * resolution)))
        backend = GpuBackend(p, gpu_ctx)
        if check_backend is not None:
            check_backend(backend)
        gpu = Renderer(p, backend)
        try:
            gpu.run(2)
            early = rel_rmse(gpu.image, cpu_early)
            gpu.run(12)
            errors[resolution] = (early, rel_rmse(gpu.image, cpu.image))
            assert gpu.counters.values["Deep shadow maps/built"] == 12
            assert np.all(np.isfinite(gpu.image)) and np.all(gpu.image >= 0)
        finally:
            gpu.close()
    return errors


def test_gpu_deep_shadow_map_converges_to_the_cpu_reference(gpu_ctx, tmp_path):
    errors = _errors_against_cpu(gpu_ctx, smoke_scene(tmp_path, beams_per_pass=1500,
                                                      max_bounces=2))
    for early, late in errors.values():
        assert late < 0.8 * early, errors
    assert errors[24][1] < errors[6][1], errors
    assert errors[24][1] < 0.02, errors


def test_surfaces_lit_through_smoke_use_light_space_maps(gpu_ctx, tmp_path):
    """A floor lit by a spot light through absorbing smoke: the GPU's surface pass takes the
    light leg from the light-space deep shadow map and the camera leg from the camera map;
    against the CPU's ray-marched shadow rays the error falls with passes and resolution."""
    import copy

    from beamviz.scene.load import scene_from_dict
    from tests.hetero_scenes import BASE

    data = copy.deepcopy(BASE)
    data["light"] = [{"type": "spot", "position": [0.2, 2.8, 0.1], "direction": [0, -1, 0],
                      "cone_angle": 35.0, "power": [30.0, 30.0, 30.0]}]
    data["medium"][0].update(type="grid", sigma_a=[2.0] * 3, sigma_s=[0.0] * 3,
                             box={"min": [-1, 0.5, -1], "max": [1, 2, 1]},
                             noise={"seed": 4, "resolution": [16, 16, 16], "frequency": 3.0})
    data["shape"] = [{"type": "quad", "center": [0, 0, 0], "normal": [0, 1, 0],
                      "size": [3.0, 3.0]}]
    data["camera"].update(position=[0.0, 1.2, 3.4], look_at=[0.0, 0.3, 0.0])
    scene = scene_from_dict(data, base_dir=tmp_path)

    def uses_light_maps(backend):
        assert backend.surface_pass.supported and backend.surface_pass.shadow_maps

    errors = _errors_against_cpu(gpu_ctx, scene, uses_light_maps)
    # Measured on llvmpipe: 8.5 % → 7.7 % (6 texels: the light map's filter bias dominates
    # and shrinks only with the radius) and 1.8 % → 1.4 % (24 texels) from 2 to 14 passes.
    for early, late in errors.values():
        assert late < early, errors
    assert errors[24][1] < 0.5 * errors[6][1], errors
    assert errors[24][1] < 0.02, errors
