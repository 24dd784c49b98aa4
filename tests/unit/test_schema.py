"""The scene schema: the shipped JSON Schema is current, valid draft-07, and agrees with the
loader on what a scene file may hold; the loader's hints and the docs list every key.

The JSON Schema is checked by an independent validator (jsonschema), so a mistake in the
generator shows as a disagreement with the loader.
"""

from __future__ import annotations

import re
import tomllib
from pathlib import Path
from typing import Any

import pytest
from jsonschema import Draft7Validator

from beamviz import cli
from beamviz.errors import SceneError
from beamviz.scene import load, schema
from beamviz.scene.load import scene_from_dict
from tests.scenes import with_changes

REPO = Path(__file__).resolve().parents[2]
SHIPPED = REPO / "docs" / "scene.schema.json"
SCENE_FORMAT_DOC = REPO / "docs" / "scene-format.md"
BASE = tomllib.loads((REPO / "scenes" / "spotlight_fog.toml").read_text(encoding="utf-8"))
VALIDATOR = Draft7Validator(schema.json_schema())


def test_shipped_schema_is_current() -> None:
    assert SHIPPED.read_text(encoding="utf-8") == schema.json_schema_text(), (
        "docs/scene.schema.json is stale: run `beamviz schema -o docs/scene.schema.json`")


def test_schema_command_prints_it(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["schema"]) == 0
    assert capsys.readouterr().out == schema.json_schema_text()


def test_schema_is_valid_draft7() -> None:
    Draft7Validator.check_schema(schema.json_schema())


@pytest.mark.parametrize("path", sorted((REPO / "scenes").glob("*.toml")), ids=lambda p: p.stem)
def test_bundled_scenes_follow_the_schema(path: Path) -> None:
    data = tomllib.loads(path.read_text(encoding="utf-8"))
    assert [e.message for e in VALIDATOR.iter_errors(data)] == []


# Edits of spotlight_fog that both the loader and the JSON Schema must refuse (the key the
# loader names), or both accept.
REFUSED = [
    ({"film.width": 0}, "film.width"),
    ({"film.height": 16385}, "film.height"),
    ({"camera.fov": 180}, "camera.fov"),
    ({"camera.focus_distance": 0}, "camera.focus_distance"),
    ({"render.alpha": 0.0}, "render.alpha"),
    ({"render.kernel": "gauss"}, "render.kernel"),
    ({"render.jitter": 1}, "render.jitter"),
    ({"render.passes": "2"}, "render.passes"),
    ({"render.surface_radius": -1.0}, "render.surface_radius"),
    ({"light[0].type": "area"}, "light[0].type"),
    ({"light[0].power": [1.0, -1.0, 1.0]}, "light[0].power[1]"),
    ({"light[0].cone_angle": 91}, "light[0].cone_angle"),
    ({"light[0].flux": 1.0}, "light[0].flux"),
    ({"medium[0].g": 1.0}, "medium[0].g"),
    ({"medium[0].sigma_s": [0.1, 0.1]}, "medium[0].sigma_s"),
    ({"medium[0].box.centre": [0.0, 0.0, 0.0]}, "medium[0].box.centre"),
    ({"shape[0].size": 3.0}, "shape[0].size"),
    ({"shape[0].radius": 1.0}, "shape[0].radius"),  # a sphere's key on a quad
    ({"shape[1].material.albedo": 1.5}, "shape[1].material.albedo[0]"),
    ({"shape[1].material.ior": 1.5}, "shape[1].material.ior"),  # dielectric key on diffuse
    ({"shape[1].material.type": "glass"}, "shape[1].material.type"),
    ({"sky": {}}, "sky"),
    ({"light": []}, "light"),
]
ACCEPTED = [
    {"shape[1].material.albedo": 0.5},
    {"camera.lens_radius": 0.02, "camera.focus_distance": 3.0},
    {"render.kernel": "epanechnikov", "render.surface_radius": 0.05},
    {"shape[0].tangent": [1.0, 0.0, 0.0]},
    {"shape[1].material": {"type": "dielectric", "ior": 1.33}},
]


def _edited(changes: dict[str, Any]) -> dict[str, Any]:
    """BASE with changes keyed by the loader's key paths (``light[0].power``)."""
    return with_changes(BASE, **{re.sub(r"\[(\d+)\]", r".\1", k): v
                                 for k, v in changes.items()})


@pytest.mark.parametrize(("changes", "key"), REFUSED, ids=[k for _, k in REFUSED])
def test_loader_and_schema_refuse_the_same_edits(changes: dict[str, Any], key: str) -> None:
    data = _edited(changes)
    with pytest.raises(SceneError) as err:
        scene_from_dict(data)
    assert err.value.key == key
    assert not VALIDATOR.is_valid(data)


@pytest.mark.parametrize("changes", ACCEPTED, ids=lambda c: ",".join(c))
def test_loader_and_schema_accept_the_same_edits(changes: dict[str, Any]) -> None:
    data = _edited(changes)
    scene_from_dict(data)
    assert [e.message for e in VALIDATOR.iter_errors(data)] == []


def test_a_single_table_is_an_array_of_one() -> None:
    data = {**BASE, "light": BASE["light"][0]}
    assert scene_from_dict(data).lights == scene_from_dict(BASE).lights
    assert VALIDATOR.is_valid(data)


@pytest.mark.parametrize(("changes", "key", "known"), [
    ({"camera.zoom": 1}, "camera.zoom",
     "focus_distance, fov, lens_radius, look_at, position, up"),
    ({"shape[0].thickness": 1}, "shape[0].thickness",
     "center, interior, material, normal, size, tangent, type"),
    ({"shape[1].material.roughness": 1}, "shape[1].material.roughness", "albedo, type"),
    ({"light[0].angle": 1}, "light[0].angle", "cone_angle, direction, position, power, type"),
])
def test_known_keys_hint_lists_every_key_of_the_table(changes: dict[str, Any], key: str,
                                                      known: str) -> None:
    with pytest.raises(SceneError) as err:
        scene_from_dict(_edited(changes))
    assert err.value.key == key
    assert err.value.problem == f"unknown key (known keys here: {known})"


def test_known_keys_hint_names_optional_render_keys() -> None:
    # A subset: [render] gains keys more often than the tables above.
    with pytest.raises(SceneError) as err:
        scene_from_dict(_edited({"render.sead": 1}))
    known = set(err.value.problem.split("known keys here: ")[1].rstrip(")").split(", "))
    assert {"seed", "surface_radius", "surface_alpha", "dsm_slices", "jitter"} <= known


@pytest.mark.parametrize(("variants", "registry"), [
    (schema.LIGHT, load.LIGHT_TYPES), (schema.MEDIUM, load.MEDIUM_TYPES),
    (schema.SHAPE, load.GEOMETRY_TYPES), (schema.MATERIAL, load.MATERIAL_TYPES),
], ids=["light", "medium", "shape", "material"])
def test_every_declared_type_has_a_builder(variants: schema.Variants, registry: dict) -> None:
    assert list(variants.types) == list(registry)


def _all_keys(spec: schema.Table | schema.Variants) -> set[str]:
    keys = set(spec.by_name()) if isinstance(spec, schema.Table) else {
        name for kind in spec.types for name in spec.by_name(kind)}
    tables = [k.table for k in (spec.keys if isinstance(spec, schema.Table) else
                                [*spec.common, *(k for t in spec.types.values() for k in t.keys)])
              if k.table is not None]
    return keys.union(*(_all_keys(t) for t in tables))


def test_scene_format_doc_names_every_key() -> None:
    named = set(re.findall(r"`\[*([a-z_]+)\]*`", SCENE_FORMAT_DOC.read_text(encoding="utf-8")))
    assert _all_keys(schema.SCENE) - named == set()
