"""`Renderer` with the GPU backend: the radius of pass i for each GPU estimator equals the
closed form, and it is the radius the backend gets in `run_pass`."""

from __future__ import annotations

import pytest

from beamviz.estimators import registry
from beamviz.render import Renderer
from beamviz.render_gpu import GpuBackend
from beamviz.scene.prepare import prepare
from tests.scenes import fog_box
from tests.schedule import ALPHAS, RecordingBackend, check_radii_handed_to_backend, check_schedule


@pytest.mark.parametrize("name", registry.GPU_ESTIMATORS)
def test_gpu_renderer_radius_is_the_closed_form(gpu_ctx, name):
    for alpha in ALPHAS:
        prepared = prepare(fog_box(**{
            "render.alpha": alpha, "render.radius": 0.07, "render.surface_radius": 0.2,
            "render.surface_alpha": 0.6, "film.width": 4, "film.height": 4,
            "render.beams_per_pass": 200}))
        backend = RecordingBackend(GpuBackend(prepared, gpu_ctx, estimator=name))
        renderer = Renderer(prepared, backend)
        try:
            check_schedule(renderer, registry.get(name).dimension)
            if alpha == 0.8:
                check_radii_handed_to_backend(renderer, registry.get(name).dimension)
        finally:
            renderer.close()
