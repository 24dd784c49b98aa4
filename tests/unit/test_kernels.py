"""The shooter's compiled kernels against the numpy code they mirror."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from beamviz.scene.load import load_scene, scene_from_dict
from beamviz.scene.prepare import prepare
from beamviz.shoot import kernels
from beamviz.shoot.lights import light_probabilities, sample_emission
from beamviz.shoot.rng import pass_rng
from tests.unit.test_medium_boundaries import SCENE


def _kernel_media_across(prepared, tri, to_front, pos):
    """kernels.medium_across for each crossing: the media past surfaces of triangles `tri`."""
    stab = prepared.surfaces
    boxes = [md.box for md in prepared.scene.media]
    tables = (stab.front_medium.astype(np.int64), stab.back_medium.astype(np.int64),
              stab.box_of.astype(np.int64), np.array([b is not None for b in boxes]),
              np.array([b.min if b else (0, 0, 0) for b in boxes], float).reshape(-1, 3),
              np.array([b.max if b else (0, 0, 0) for b in boxes], float).reshape(-1, 3))
    surface = prepared.triangle_surface[tri]
    return np.array([kernels.medium_across(int(s), bool(f), *p, *tables)
                     for s, f, p in zip(surface, to_front, pos, strict=True)], np.int64)


def test_the_kernels_medium_across_is_the_scenes():
    """Touching boxes (smoke on haze), a box of fog, and media filling closed shapes."""
    scenes = (prepare(scene_from_dict(SCENE)), prepare(load_scene("scenes/spotlight_fog.toml")),
              prepare(load_scene("scenes/underwater.toml")))
    for k, prepared in enumerate(scenes):
        rng = np.random.default_rng(5)
        n = 4000
        tri = rng.integers(0, len(prepared.triangle_surface), n)
        to_front = rng.random(n) < 0.5
        # Points all over the scene, and packed about its centre.
        pos = prepared.engine.centre + np.where(rng.random((n, 1)) < 0.5,
                                                rng.uniform(-3, 3, (n, 3)),
                                                rng.uniform(-0.5, 0.5, (n, 3)))
        medium = _kernel_media_across(prepared, tri, to_front, pos)
        expected = prepared.medium_across(prepared.triangle_surface[tri], to_front, pos)
        assert np.array_equal(medium, expected)
        assert len(np.unique(expected)) > 1
        surface = prepared.triangle_surface[tri]
        side = np.where(to_front, prepared.surfaces.front_medium[surface],
                        prepared.surfaces.back_medium[surface])
        assert k > 0 or np.any(expected != side)  # the box that holds the point decided


def test_the_light_choice_is_numpys_weighted_choice():
    """ocean's five lights, of unequal flux and one of them dark: the kernel's light choice
    is rng.choice(count, n, p) from the same numbers, on one range or several, and the
    generator ends where that choice and the starts' (n, 3) numbers leave it."""
    lights = prepare(load_scene("scenes/ocean.toml")).lights
    lights = replace(lights, power=lights.power * np.array([[1.0], [0.0], [3.0], [0.5], [1.0]]))
    prob = light_probabilities(lights)
    assert prob[1] == 0 and len(set(prob[prob > 0])) > 1
    n = 5000
    reference = pass_rng(3, 1)
    expected = reference.choice(lights.count, size=n, p=prob)
    reference.random((n, 3))
    for ranges in ([(0, n)], [(0, 1024), (1024, 4096), (4096, n)]):
        rng = pass_rng(3, 1)
        emission = sample_emission(lights, rng, n, ranges=ranges)
        assert np.array_equal(emission.light, expected)
        assert rng.bit_generator.state == reference.bit_generator.state
