"""Near-parallel camera-ray/beam pairs on the GPU (passes/beams.glsl's second draw, the
vanishing-point squares, and its Beam×Beam 2D form; docs/numerics.md).

The progressive GPU image of a sunbeam seen end-on is checked against the independent
quadrature of tests/analytic.py, and single passes against the float64 CPU reference,
including a grid medium (whose chord is integrated by Gauss–Legendre).
"""

from __future__ import annotations

import numpy as np
import pytest

from beamviz.numerics import PARALLEL_EPS
from beamviz.render import Renderer, shoot_for_pass
from beamviz.render_gpu import GpuBackend
from beamviz.scene.load import scene_from_dict
from beamviz.scene.prepare import prepare
from tests.gpu.matching import assert_matches, both_backends
from tests.scenes import with_changes
from tests.sunbeam import (
    BEAMS,
    PASSES,
    TOLERANCE,
    block_errors,
    sunbeam_dict,
    sunbeam_reference,
    sunbeam_scene,
)


@pytest.mark.parametrize(("g", "looking_up"),
                         [(0.0, True), (0.9, True), (-0.9, True), (-0.9, False), (0.9, False)])
def test_gpu_sunbeam_seen_end_on_matches_the_quadrature(gpu_ctx, g, looking_up):
    prepared = prepare(sunbeam_scene(g, looking_up=looking_up, beams=BEAMS))
    renderer = Renderer(prepared, GpuBackend(prepared, gpu_ctx))
    try:
        renderer.run(PASSES)
    finally:
        renderer.close()
    errors = block_errors(renderer.image, sunbeam_reference(prepared))
    assert np.abs(errors).max() < TOLERANCE, errors


def _near_parallel_pixels(prepared) -> int:
    """Pixels whose ray is within sin²θ < PARALLEL_EPS of the beams (all travel along −y)."""
    dirs = prepared.camera.pixel_directions()
    return int(np.count_nonzero(1.0 - dirs[:, 1] ** 2 < PARALLEL_EPS))


def _gpu_matches_cpu(ctx, prepared, jitter=(0.0, 0.0)):
    shot = shoot_for_pass(prepared, 1, needs_points=False)
    radius = prepared.settings.radius
    gpu, cpu = both_backends(ctx, prepared, shot.beams, radius, jitter)
    assert_matches(gpu, cpu, min_lit=prepared.camera.width * prepared.camera.height)


@pytest.mark.parametrize("kernel", ["box", "epanechnikov"])
@pytest.mark.parametrize("looking_up", [True, False])
def test_gpu_matches_cpu_on_near_parallel_pairs(gpu_ctx, kernel, looking_up):
    data = with_changes(sunbeam_dict(0.6, looking_up=looking_up), **{"render.kernel": kernel})
    prepared = prepare(scene_from_dict(data))
    assert _near_parallel_pixels(prepared) >= 20
    _gpu_matches_cpu(gpu_ctx, prepared, jitter=(0.21, -0.33))


def test_gpu_matches_cpu_on_near_parallel_pairs_in_a_grid(gpu_ctx, tmp_path):
    """A constant-density grid: its deep shadow map and the CPU's march are both exact, so
    the Gauss–Legendre chords are compared alone."""
    np.save(tmp_path / "ones.npy", np.ones((4, 4, 4), np.float32))
    data = with_changes(sunbeam_dict(0.6), **{
        "medium.0.type": "grid", "medium.0.file": "ones.npy",
        "medium.0.sigma_s": [0.4, 0.4, 0.4]})
    prepared = prepare(scene_from_dict(data, base_dir=tmp_path))
    _gpu_matches_cpu(gpu_ctx, prepared)
