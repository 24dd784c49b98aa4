"""Analytic single scattering: a point light in a box of fog, max_bounces = 0.

The CPU reference (shooter + Beam×Beam 1D) must converge to the 1D quadrature of the
single-scattering integral along each camera ray (tests/analytic.py), for isotropic and
forward-scattering media, and its error must fall as passes accumulate. (Adaptive beam
widths: tests/gpu/test_adaptive_widths.py, on the GPU, which matches this reference pass by
pass.)
"""

from __future__ import annotations

import numpy as np
import pytest

from beamviz.render import Renderer
from beamviz.render_cpu import CpuBackend
from beamviz.scene.prepare import prepare
from tests.analytic import check_single_scattering_convergence, single_scattering_scene
from tests.scenes import fog_box


@pytest.mark.parametrize("g", [0.0, 0.6])
def test_converges_to_quadrature(g):
    prepared = prepare(single_scattering_scene(g))
    check_single_scattering_convergence(Renderer(prepared, CpuBackend(prepared)), g)


def test_zero_albedo_medium_gives_no_medium_light():
    scene = fog_box(**{"medium.0.sigma_s": [0.0, 0.0, 0.0]})
    prepared = prepare(scene)
    renderer = Renderer(prepared, CpuBackend(prepared))
    renderer.run(1)
    assert renderer.counters.values["Shooter/beams"] == 0
    assert np.all(renderer.image == 0.0)
