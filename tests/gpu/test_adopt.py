"""`GpuBackend.adopt`: a new view of the same world (a viewer camera move) keeps every GL
resource, and its passes equal those of a backend built for that view from scratch."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from beamviz.render import shoot_for_pass
from beamviz.render_gpu import GpuBackend
from beamviz.scene.load import load_scene
from beamviz.scene.prepare import prepare

ROOT = Path(__file__).resolve().parents[2]


def _scene(name, width=48, height=32):
    scene = load_scene(ROOT / "scenes" / f"{name}.toml")
    return replace(scene, film=replace(scene.film, width=width, height=height))


def _moved(scene, offset):
    position = tuple(float(x) + offset for x in scene.camera.position)
    return replace(scene, camera=replace(scene.camera, position=position),
                   render=replace(scene.render, alpha=0.6))


@pytest.mark.parametrize("name", ["spotlight_fog", "smoke_shaft", "lighthouse"])
def test_an_adopted_view_renders_what_a_new_backend_renders(gpu_ctx, name):
    first = prepare(_scene(name))
    moved = prepare(_moved(first.scene, 0.05), reuse=first)
    shot = shoot_for_pass(moved, 2, needs_points=False)
    backend = GpuBackend(first, gpu_ctx)
    fresh = GpuBackend(moved, gpu_ctx)
    try:
        backend.render_pass(shot.beams, 0.02, (0.1, 0.2), pass_index=2)
        resources = (backend.surface_pass, backend.camera_media, backend.shaders)
        assert backend.adopt(moved)
        assert (backend.surface_pass, backend.camera_media, backend.shaders) == resources
        got = backend.render_pass(shot.beams, 0.02, (0.1, 0.2), pass_index=2,
                                  surface_photons=shot.surface_photons, surface_radius=0.05)
        expected = fresh.render_pass(shot.beams, 0.02, (0.1, 0.2), pass_index=2,
                                     surface_photons=shot.surface_photons, surface_radius=0.05)
    finally:
        backend.close()
        fresh.close()
    assert got.max() > 0
    np.testing.assert_array_equal(got, expected)


def test_a_new_film_size_is_not_adopted(gpu_ctx):
    first = prepare(_scene("spotlight_fog"))
    resized = prepare(_scene("spotlight_fog", 40, 40), reuse=first)
    backend = GpuBackend(first, gpu_ctx)
    try:
        assert not backend.adopt(resized)
        assert backend.prepared is first
    finally:
        backend.close()
