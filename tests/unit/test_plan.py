"""The plan: derived from the prepared scene alone, followed by the renderer, and shown by
the counters. Forcing an unneeded stage changes nothing but the time."""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import pytest

from beamviz.plan import plan_for
from beamviz.render import Renderer
from beamviz.render_cpu import CpuBackend
from beamviz.scene.load import load_scene, scene_from_dict
from beamviz.scene.prepare import prepare
from tests.scenes import FOG_BOX

SCENES = Path(__file__).resolve().parents[2] / "scenes"

# Expected plan of every bundled scene: (beams, multiple scattering, surface light,
# attenuation, heterogeneous, shadow maps, depth of field, surface photons, camera paths).
EXPECTED = {
    "spotlight_fog": (True, True, True, True, False, True, False, True, False),
    "smoke_shaft": (True, True, True, True, True, True, False, True, False),
    "bumpy_sphere": (True, True, True, True, False, True, False, True, False),
    "lighthouse": (True, True, True, True, False, True, False, True, True),
    "underwater": (True, True, False, True, False, False, False, False, True),
    "cars": (True, True, True, True, False, True, True, True, False),
    "cars_smoke": (True, True, True, True, True, True, True, True, False),
    "flashlights": (True, True, True, True, False, True, True, True, False),
    "disco": (True, True, True, True, False, True, True, True, True),
    "ocean": (True, True, False, True, False, False, False, False, True),
    "caustic_box": (False, False, True, False, False, True, False, True, False),
}


def _flags(plan):
    return tuple(effect.on for effect in plan.stages().values())


@pytest.mark.parametrize("path", sorted(SCENES.glob("*.toml")), ids=lambda p: p.stem)
def test_bundled_scene_plans(path):
    assert path.stem in EXPECTED, f"add {path.stem} to the expected plan table"
    assert _flags(plan_for(prepare(load_scene(path)))) == EXPECTED[path.stem]


def _floor_scene(*, drop_medium: bool = False, **medium):
    data = copy.deepcopy(FOG_BOX)
    data["light"][0]["position"] = [0.0, 1.0, 0.0]
    data["shape"] = [{"type": "quad", "center": [0.0, -1.0, 0.0], "normal": [0.0, 1.0, 0.0],
                      "size": [4.0, 4.0]}]
    data["camera"].update(position=[0.0, 0.5, 3.0], look_at=[0.0, -1.0, 0.0])
    if drop_medium:
        data.pop("medium")
    else:
        data["medium"][0].update(medium)
    return scene_from_dict(data)


def test_scene_without_medium_draws_no_beams():
    prepared = prepare(_floor_scene(drop_medium=True))
    plan = plan_for(prepared)
    assert not plan.photon_beams.on and "no medium" in plan.photon_beams.why
    renderer = Renderer(prepared, CpuBackend(prepared))
    renderer.run(2)
    c = renderer.counters.values
    assert c["Shooter/light paths"] == 0 and c["Beams/drawn"] == 0
    assert c["Deep shadow maps/built"] == 0
    assert renderer.image.max() > 0  # the floor is still lit


def test_absorbing_medium_plan_and_forced_shooter_changes_nothing():
    prepared = prepare(_floor_scene(sigma_s=[0.0, 0.0, 0.0], sigma_a=[0.3, 0.2, 0.1]))
    plan = plan_for(prepared)
    assert not plan.photon_beams.on and "absorbs" in plan.photon_beams.why
    assert plan.medium_attenuation.on
    planned = Renderer(prepared, CpuBackend(prepared))
    forced = Renderer(prepared, CpuBackend(prepared), force=frozenset({"photon_beams"}))
    planned.run(2)
    forced.run(2)
    assert forced.counters.values["Shooter/light paths"] > 0
    assert forced.counters.values["Beams/drawn"] == 0
    # An absorbing medium stores no beams, so the forced shooter adds exactly nothing.
    np.testing.assert_array_equal(forced.image, planned.image)


def test_single_scattering_plan():
    plan = plan_for(prepare(scene_from_dict(FOG_BOX)))
    assert plan.photon_beams.on and not plan.multiple_scattering.on
    assert "max_bounces = 0" in plan.multiple_scattering.why
    assert not plan.surface_direct_light.on
    assert not plan.heterogeneous_media.on


def test_specular_only_scene_builds_no_shadow_maps_and_stores_no_surface_photons():
    data = copy.deepcopy(FOG_BOX)
    data["shape"] = [{"type": "sphere", "center": [0.0, -1.0, 0.0], "radius": 0.5,
                      "material": {"type": "mirror"}}]
    prepared = prepare(scene_from_dict(data))
    plan = plan_for(prepared)
    assert not plan.surface_direct_light.on and not plan.shadow_maps.on
    assert not plan.surface_photons.on
    renderer = Renderer(prepared, CpuBackend(prepared))
    renderer.run(1)
    assert renderer.counters.values["Surface photons/stored"] == 0


def test_depth_of_field_plan():
    data = copy.deepcopy(FOG_BOX)
    data["camera"].update(lens_radius=0.05, focus_distance=2.0)
    plan = plan_for(prepare(scene_from_dict(data)))
    assert plan.depth_of_field.on and "0.05" in plan.depth_of_field.why
    assert not plan_for(prepare(scene_from_dict(FOG_BOX))).depth_of_field.on


def test_unknown_forced_stage_is_refused():
    prepared = prepare(scene_from_dict(FOG_BOX))
    with pytest.raises(ValueError, match="unknown stage"):
        Renderer(prepared, CpuBackend(prepared), force=frozenset({"caustics"}))
