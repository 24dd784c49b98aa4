"""`prepare(scene, reuse=...)`: a camera move, a film resize or new render settings keep the
tables and the ray engine, and the result equals a fresh `prepare` of the new scene."""

from __future__ import annotations

import dataclasses
from dataclasses import fields, replace
from pathlib import Path

import numpy as np
import pytest

from beamviz.render import Renderer
from beamviz.render_cpu import CpuBackend
from beamviz.scene.load import load_scene
from beamviz.scene.prepare import prepare, same_world

SCENES = sorted((Path(__file__).resolve().parents[2] / "scenes").glob("*.toml"))


def _equal(a, b) -> bool:
    if isinstance(a, np.ndarray):
        return np.array_equal(a, b)
    if dataclasses.is_dataclass(a) and not isinstance(a, type):
        return all(_equal(getattr(a, f.name), getattr(b, f.name)) for f in fields(a))
    if isinstance(a, tuple | list):
        return len(a) == len(b) and all(_equal(x, y) for x, y in zip(a, b, strict=True))
    return a == b


def _moved(scene):
    camera = replace(scene.camera,
                     position=tuple(float(x) + 0.3 for x in scene.camera.position))
    return replace(scene, camera=camera, film=replace(scene.film, width=37, height=21),
                   render=replace(scene.render, alpha=0.5, beams_per_pass=300))


@pytest.mark.parametrize("path", SCENES, ids=lambda p: p.stem)
def test_reuse_equals_a_fresh_prepare(path):
    scene = load_scene(path)
    first = prepare(scene)
    moved = _moved(scene)
    assert same_world(scene, moved)
    reused = prepare(moved, reuse=first)
    fresh = prepare(moved)
    assert reused.engine is first.engine  # the ray engine is not built again
    for field in fields(fresh):
        if field.name != "engine":
            assert _equal(getattr(reused, field.name), getattr(fresh, field.name)), field.name


def test_a_changed_world_is_prepared_again():
    scene = load_scene(next(p for p in SCENES if p.stem == "spotlight_fog"))
    first = prepare(scene)
    assert scene.media
    other = replace(scene, media=())
    assert not same_world(scene, other)
    assert prepare(other, reuse=first).engine is not first.engine


def test_reused_scene_renders_the_same_image():
    scene = load_scene(next(p for p in SCENES if p.stem == "spotlight_fog"))
    moved = replace(_moved(scene), film=replace(scene.film, width=24, height=16))
    images = []
    for prepared in (prepare(moved, reuse=prepare(scene)), prepare(moved)):
        renderer = Renderer(prepared, CpuBackend(prepared))
        renderer.run(1)
        images.append(renderer.image)
    np.testing.assert_array_equal(images[0], images[1])
