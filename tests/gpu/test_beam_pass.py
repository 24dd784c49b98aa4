"""GPU = CPU: the beam splat pass reproduces the float64 reference for the same beams.

Each case renders one pass with identical beams, radius and jitter on both backends and
requires a relative RMSE below 1e-3 (float32 arithmetic in the fragment shader against the
float64 reference; rounding near the kernel edge and the occlusion test flips whole
contributions of only a handful of pixels).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from beamviz.accuracy.metrics import rel_rmse
from beamviz.beams import BeamBatch
from beamviz.render import Renderer
from beamviz.render_cpu import CpuBackend
from beamviz.render_gpu import GpuBackend
from beamviz.scene.load import load_scene, scene_from_dict
from beamviz.scene.prepare import prepare
from beamviz.shoot.shooter import shoot_pass
from tests.gpu.matching import TOLERANCE, assert_matches
from tests.scenes import FOG_BOX

JITTER = (0.23, -0.31)


def _compare(ctx, prepared, beams: BeamBatch, radius: float, *, min_lit: int = 20):
    cpu = CpuBackend(prepared)
    gpu = GpuBackend(prepared, ctx)
    try:
        empty = cpu.render_pass(BeamBatch.empty(), radius, JITTER)
        ref = cpu.render_pass(beams, radius, JITTER) - empty
        got = gpu.render_pass(beams, radius, JITTER) - empty
    finally:
        gpu.close()
    assert_matches(got, ref, min_lit=min_lit)
    return ref


def _scene(data, width=64, height=48):
    scene = scene_from_dict(data)
    return replace(scene, film=replace(scene.film, width=width, height=height))


def test_box_medium(gpu_ctx):
    scene = load_scene("scenes/spotlight_fog.toml")
    prepared = prepare(replace(scene, film=replace(scene.film, width=64, height=48)))
    _compare(gpu_ctx, prepared, shoot_pass(prepared, 1, 3000).beams, 0.02)


def test_sphere_bounded_medium(gpu_ctx):
    data = {
        "camera": {"position": [0.0, 0.3, 3.0], "look_at": [0.0, 0.0, 0.0], "fov": 45},
        "render": {"max_bounces": 4, "seed": 3},
        "light": [{"type": "point", "position": [0.1, 0.2, 0.0], "power": [5.0, 4.0, 3.0]}],
        "medium": [{"name": "ball", "type": "homogeneous", "sigma_a": [0.1, 0.2, 0.3],
                    "sigma_s": [1.0, 0.8, 0.6], "g": 0.4}],
        "shape": [{"type": "sphere", "center": [0.0, 0.0, 0.0], "radius": 1.0,
                   "material": {"type": "null"}, "interior": "ball"}],
    }
    prepared = prepare(_scene(data))
    _compare(gpu_ctx, prepared, shoot_pass(prepared, 1, 2000).beams, 0.03)


def test_medium_filling_the_scene_camera_inside(gpu_ctx):
    data = {**FOG_BOX, "render": {**FOG_BOX["render"], "max_bounces": 3},
            "shape": [{"type": "quad", "center": [0.0, -1.0, 0.0], "normal": [0.0, 1.0, 0.0],
                       "size": [6.0, 6.0]}]}
    prepared = prepare(_scene(data))
    assert prepared.camera_medium == 0
    _compare(gpu_ctx, prepared, shoot_pass(prepared, 1, 2000).beams, 0.03)


def _beams(origins, directions, lengths, power=1.0):
    origins = np.asarray(origins, float)
    d = np.asarray(directions, float)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    n = len(origins)
    return BeamBatch.build(origins, d, np.asarray(lengths, float), np.full((n, 3), power),
                           np.zeros(n, int), np.zeros(n, int), np.arange(n))


def test_beams_crossing_the_near_plane_and_behind_the_eye(gpu_ctx):
    # The camera sits at (0, 0, 3) looking down -z inside the fog box; these beams start
    # behind the eye and pass beside it into the view.
    prepared = prepare(_scene(FOG_BOX))
    rng = np.random.default_rng(4)
    n = 60
    offsets = rng.uniform(-0.4, 0.4, size=(n, 2))
    origins = np.column_stack([offsets, np.full(n, 3.8)])
    targets = np.column_stack([rng.uniform(-1, 1, size=(n, 2)), np.full(n, -2.0)])
    beams = _beams(origins, targets - origins, np.linalg.norm(targets - origins, axis=1))
    _compare(gpu_ctx, prepared, beams, 0.02, min_lit=200)


def test_beams_seen_almost_end_on(gpu_ctx):
    prepared = prepare(_scene(FOG_BOX))
    n = 24
    angle = np.radians(np.linspace(0.4, 6.0, n))  # angle between the beam and the view axis
    phi = np.linspace(0, 2 * np.pi, n, endpoint=False)
    origins = np.column_stack([0.3 * np.cos(phi), 0.3 * np.sin(phi), np.full(n, 1.0)])
    dirs = np.column_stack([np.sin(angle) * np.cos(phi), np.sin(angle) * np.sin(phi),
                            -np.cos(angle)])
    _compare(gpu_ctx, prepared, _beams(origins, dirs, np.full(n, 4.0)), 0.02, min_lit=50)


def test_eye_inside_a_beam(gpu_ctx):
    prepared = prepare(_scene(FOG_BOX))
    beams = _beams([[0.05, 0.0, 3.5], [-1.0, 0.3, 2.9]], [[0.0, 0.1, -1.0], [1.0, 0.0, -0.05]],
                   [5.0, 2.0])
    _compare(gpu_ctx, prepared, beams, 0.3, min_lit=200)


def test_surface_occluding_half_a_beam(gpu_ctx):
    data = {**FOG_BOX,
            "shape": [{"type": "quad", "center": [0.5, 0.0, 1.0], "normal": [0.0, 0.0, 1.0],
                       "size": [1.0, 3.0]}]}
    prepared = prepare(_scene(data))
    beams = _beams([[-1.0, 0.2, 0.0], [-1.0, -0.4, -0.5]], [[1.0, 0.0, 0.0], [1.0, 0.1, 0.0]],
                   [2.0, 2.0])
    ref = _compare(gpu_ctx, prepared, beams, 0.05, min_lit=30)
    # The quad hides the right half (x > 0): the reference itself must show the cut.
    cols = np.flatnonzero(ref.sum(axis=(0, 2)) > 0)
    assert cols.max() <= 32 + 2, cols


@pytest.mark.parametrize("kernel", ["box", "epanechnikov"])
def test_progressive_gpu_equals_cpu(gpu_ctx, kernel):
    scene = _scene({**FOG_BOX, "render": {**FOG_BOX["render"], "kernel": kernel,
                                          "jitter": True, "beams_per_pass": 1500}}, 32, 24)
    prepared = prepare(scene)
    cpu = Renderer(prepared, CpuBackend(prepared))
    gpu = Renderer(prepared, GpuBackend(prepared, gpu_ctx))
    try:
        cpu.run(4)
        gpu.run(4)
    finally:
        gpu.close()
    assert rel_rmse(gpu.image, cpu.image) < TOLERANCE
    assert gpu.backend.beam_pass.reallocations == 1  # the instance buffer is reused
