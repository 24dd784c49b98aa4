"""Adaptive beam widths on the GPU: each billboard its own, conservative, coverage and the
kernel radius at the blur point, against the float64 CPU reference on the same beams (cones
from a spot light with a clamp that acts at both ends, mirrored and scattered beams, and the
near-parallel pairs of a sunbeam seen end-on), and the analytic single-scattering answer."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from beamviz.render import Renderer, shoot_for_pass
from beamviz.render_gpu import GpuBackend
from beamviz.scene.load import scene_from_dict
from beamviz.scene.prepare import prepare
from tests.analytic import check_single_scattering_convergence, single_scattering_scene
from tests.gpu.matching import assert_matches, both_backends
from tests.scenes import FOG_BOX, with_changes
from tests.sunbeam import sunbeam_dict

SPOT_MIRROR = with_changes(FOG_BOX, **{
    "film.width": 40, "film.height": 32, "render.beams_per_pass": 3000,
    "render.max_bounces": 2, "render.beam_width": "adaptive",
    "render.beam_width_min": 0.01, "render.beam_width_max": 0.08,
    "camera.position": [0.0, 0.5, 3.0],
    "light.0": {"type": "spot", "position": [0.0, 1.5, 0.0], "direction": [0.3, -1.0, 0.0],
                "cone_angle": 30.0, "power": [20.0, 20.0, 20.0]},
    "shape": [{"type": "quad", "center": [0.0, -1.0, 0.0], "normal": [0.0, 1.0, 0.0],
               "size": [3.0, 3.0], "material": {"type": "mirror"}}]})


def _gpu_matches_cpu(ctx, prepared, radius, jitter=(0.17, -0.29)):
    shot = shoot_for_pass(prepared, 2, needs_points=False)
    widths = shot.beams["width"]
    assert widths.min() < widths.max()  # the beams' widths differ: the case tests them
    gpu, cpu = both_backends(ctx, prepared, shot.beams, radius, jitter)
    return assert_matches(gpu, cpu, min_lit=prepared.camera.width * prepared.camera.height // 2)


def test_gpu_matches_cpu_on_cones_and_mirrored_beams(gpu_ctx):
    prepared = prepare(scene_from_dict(SPOT_MIRROR))
    for radius in (0.05, 0.021):  # pass 1, and the widths scaled as in a later pass
        _gpu_matches_cpu(gpu_ctx, prepared, radius)


def test_gpu_matches_cpu_on_near_parallel_pairs(gpu_ctx):
    data = with_changes(sunbeam_dict(0.6), **{"render.beam_width": "adaptive",
                                              "render.max_bounces": 2})
    prepared = prepare(scene_from_dict(data))
    dirs = prepared.camera.pixel_directions()
    assert np.count_nonzero(1.0 - dirs[:, 1] ** 2 < 1e-5) >= 20
    _gpu_matches_cpu(gpu_ctx, prepared, prepared.settings.radius)


def test_gpu_adaptive_widths_converge_to_quadrature(gpu_ctx):
    scene = single_scattering_scene(0.6)
    prepared = prepare(replace(scene, render=replace(scene.render, beam_width="adaptive")))
    renderer = Renderer(prepared, GpuBackend(prepared, gpu_ctx))
    try:
        check_single_scattering_convergence(renderer, 0.6)
    finally:
        renderer.close()
