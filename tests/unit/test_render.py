"""`Renderer` wires the progressive schedule: the radius of pass i, per estimator on the CPU
backend, equals the closed form, and it is the radius the backend gets in `run_pass`."""

from __future__ import annotations

import pytest

from beamviz.estimators import registry
from beamviz.render import Renderer, make_backend
from beamviz.scene.prepare import prepare
from tests.scenes import fog_box
from tests.schedule import ALPHAS, RecordingBackend, check_radii_handed_to_backend, check_schedule


def _prepared(alpha: float, **changes):
    return prepare(fog_box(**{"render.alpha": alpha, "render.radius": 0.07,
                              "render.surface_radius": 0.2, "render.surface_alpha": 0.6,
                              **changes}))


@pytest.mark.parametrize("alpha", ALPHAS)
@pytest.mark.parametrize("name", list(registry.ESTIMATORS))
def test_cpu_renderer_radius_is_the_closed_form(name, alpha):
    prepared = _prepared(alpha)
    renderer = Renderer(prepared, make_backend(prepared, "cpu", name))
    check_schedule(renderer, registry.get(name).dimension)


@pytest.mark.parametrize("name", ["bb1d", "bp2d", "pp3d"])  # D = 1, 2, 3
def test_cpu_run_pass_hands_the_scheduled_radius_to_the_backend(name):
    prepared = _prepared(0.8, **{"film.width": 4, "film.height": 4,
                                 "render.beams_per_pass": 200})
    backend = RecordingBackend(make_backend(prepared, "cpu", name))
    check_radii_handed_to_backend(Renderer(prepared, backend), registry.get(name).dimension)
