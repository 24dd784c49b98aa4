"""Analytic single scattering: a point light in a box of fog, max_bounces = 0.

The CPU reference (shooter + Beam×Beam 1D) must converge to the 1D quadrature of the
single-scattering integral along each camera ray (tests/analytic.py), for isotropic and
forward-scattering media, and its error must fall as passes accumulate.
"""

from __future__ import annotations

import numpy as np
import pytest

from beamviz.render import Renderer
from beamviz.render_cpu import CpuBackend
from beamviz.scene.prepare import prepare
from tests.analytic import ray_box_exit, single_scattering_point_light
from tests.scenes import fog_box


def _reference(prepared, g):
    cam = prepared.camera
    dirs = cam.pixel_directions()
    exit_t = ray_box_exit(cam.position, dirs, (-4.0,) * 3, (4.0,) * 3)
    ref = single_scattering_point_light(cam.position, dirs, exit_t, np.zeros(3),
                                        prepared.lights.intensity[0], prepared.media.sigma_s[0],
                                        prepared.media.sigma_t[0], g)
    return ref.reshape(cam.height, cam.width, 3)


def _block_means(img):
    h, w = img.shape[:2]
    return img.reshape(4, h // 4, 4, w // 4, 3).mean(axis=(1, 3))


@pytest.mark.parametrize("g", [0.0, 0.6])
def test_converges_to_quadrature(g):
    # The light sits just outside the field of view, so every ray passes ≥ 0.35 m from it.
    scene = fog_box(**{"camera.position": [0.0, 1.5, 3.0], "camera.look_at": [0.0, 1.5, 0.0],
                       "medium.0.g": g, "medium.0.sigma_s": [0.4, 0.3, 0.2],
                       "render.beams_per_pass": 40000, "render.radius": 0.05})
    prepared = prepare(scene)
    ref = _reference(prepared, g)
    renderer = Renderer(prepared, CpuBackend(prepared))

    renderer.run(3)
    early = np.sqrt(np.mean((renderer.image / ref - 1.0) ** 2))
    renderer.run(48)
    img = renderer.image
    late = np.sqrt(np.mean((img / ref - 1.0) ** 2))

    blocks = _block_means(img) / _block_means(ref) - 1.0
    assert np.abs(blocks).max() < 0.03, f"block errors {blocks.max():.4f} / {blocks.min():.4f}"
    overall = img.mean(axis=(0, 1)) / ref.mean(axis=(0, 1)) - 1.0
    assert np.abs(overall).max() < 0.02, overall
    assert late < 0.6 * early, (early, late)


def test_zero_albedo_medium_gives_no_medium_light():
    scene = fog_box(**{"medium.0.sigma_s": [0.0, 0.0, 0.0]})
    prepared = prepare(scene)
    renderer = Renderer(prepared, CpuBackend(prepared))
    renderer.run(1)
    assert renderer.counters.values["Shooter/beams"] == 0
    assert np.all(renderer.image == 0.0)
