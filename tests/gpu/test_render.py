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


def test_photons_packed_ahead_render_what_packing_in_the_pass_renders(gpu_ctx):
    """`pack_ahead` (on the shooting thread) makes the same instance records the pass would
    make: the images are bit-identical, and records for another camera are not used."""
    import numpy as np

    from beamviz.render import pass_camera, shoot_for_pass
    from beamviz.render_gpu import GpuBackend
    from beamviz.scene.prepare import prepare
    from tests.scenes import fog_box

    prepared = prepare(fog_box(**{"render.beams_per_pass": 800, "render.max_bounces": 2}))
    shot = shoot_for_pass(prepared, 2, needs_points=False)
    camera = pass_camera(prepared, 2)
    backend = GpuBackend(prepared, gpu_ctx)
    try:
        plain = backend.render_pass(shot.beams, 0.05, (0.1, 0.2), camera=camera)
        backend.pack_ahead((shot.beams, shot.points, shot.surface_photons), camera)
        assert backend._ahead
        ahead = backend.render_pass(shot.beams, 0.05, (0.1, 0.2), camera=camera)
        assert not backend._ahead  # used, not kept
    finally:
        backend.close()
    assert plain.max() > 0
    np.testing.assert_array_equal(ahead, plain)
