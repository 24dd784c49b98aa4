"""The analytic single-scattering test of the CPU half, on the GPU backend."""

from __future__ import annotations

import pytest

from beamviz.render import Renderer
from beamviz.render_gpu import GpuBackend
from beamviz.scene.prepare import prepare
from tests.analytic import check_single_scattering_convergence, single_scattering_scene


@pytest.mark.parametrize("g", [0.0, 0.6])
def test_gpu_converges_to_quadrature(gpu_ctx, g):
    prepared = prepare(single_scattering_scene(g))
    renderer = Renderer(prepared, GpuBackend(prepared, gpu_ctx))
    try:
        check_single_scattering_convergence(renderer, g)
    finally:
        renderer.close()
