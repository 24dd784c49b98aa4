"""Strict scene loading: every error kind names the file, the exact key path and a fix.

Scenes are plain dicts fed to `scene_from_dict` (source "<dict>"), or TOML files written to
tmp_path and read by `load_scene` for what only a file can get wrong (syntax, encoding,
missing file, non-finite TOML literals, mesh paths relative to the scene file).
"""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from beamviz.errors import BeamvizInputError, SceneError
from beamviz.scene import model as m
from beamviz.scene.load import load_scene, scene_from_dict
from beamviz.scene.prepare import VACUUM, prepare
from tests.scenes import with_changes

REPO = Path(__file__).resolve().parents[2]
SPOTLIGHT_FOG = REPO / "scenes" / "spotlight_fog.toml"
SCENE_FORMAT_DOC = REPO / "docs" / "scene-format.md"

# A valid scene: one point light, one fog box, a floor quad and a sphere.
BASE: dict[str, Any] = {
    "film": {"width": 16, "height": 12},
    "camera": {"position": [0.0, 1.0, 4.0], "look_at": [0.0, 1.0, 0.0], "up": [0.0, 1.0, 0.0],
               "fov": 40},
    "render": {"passes": 2, "beams_per_pass": 100, "radius": 0.05, "alpha": 0.8,
               "max_bounces": 4, "seed": 3},
    "light": [{"type": "point", "position": [0.0, 2.0, 0.0], "power": [10.0, 10.0, 10.0]}],
    "medium": [{"name": "fog", "type": "homogeneous", "sigma_a": [0.01, 0.01, 0.01],
                "sigma_s": [0.2, 0.2, 0.2], "g": 0.3,
                "box": {"min": [-2.0, -0.1, -2.0], "max": [2.0, 3.0, 2.0]}}],
    "shape": [
        {"type": "quad", "center": [0.0, 0.0, 0.0], "normal": [0.0, 1.0, 0.0],
         "size": [3.0, 3.0], "material": {"type": "diffuse", "albedo": [0.5, 0.5, 0.5]}},
        {"type": "sphere", "center": [0.0, 1.0, 0.0], "radius": 0.3},
    ],
}

# Closed tetrahedron (outward winding) and the same with one face missing (not watertight).
TETRA_VERTICES = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\n"
TETRA_OBJ = TETRA_VERTICES + "f 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n"
OPEN_TETRA_OBJ = TETRA_VERTICES + "f 1 3 2\nf 1 2 4\nf 1 4 3\n"


def base(**changes: Any) -> dict[str, Any]:
    """A deep copy of BASE with dotted-path changes; a value of `...` deletes the key."""
    return with_changes(BASE, **changes)


def dict_error(data: dict[str, Any], **kwargs: Any) -> SceneError:
    with pytest.raises(SceneError) as info:
        scene_from_dict(data, **kwargs)
    return info.value


def file_error(path: Path) -> SceneError:
    with pytest.raises(SceneError) as info:
        load_scene(path)
    return info.value


def check(err: SceneError, key: str, *phrases: str) -> None:
    """The error names exactly `key`, its one-line text reads "source: key: problem" (or
    "source: problem" for the whole file), and the problem contains every phrase."""
    assert err.key == key, str(err)
    where = f"{err.source}: {key}" if key else err.source
    assert str(err) == f"{where}: {err.problem}"
    for phrase in phrases:
        assert phrase in err.problem, str(err)
    assert "\n" not in str(err)


def write(path: Path, text: str | bytes) -> Path:
    if isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_text(text, encoding="utf-8")
    return path


# ---------------------------------------------------------------------------------------------
# Positive cases


def test_base_scene_is_valid() -> None:
    scene = scene_from_dict(base())
    assert scene.source == "<dict>"
    assert scene.film == m.Film(16, 12)
    assert scene.render.radius == 0.05 and scene.render.kernel == "box"
    assert isinstance(scene.lights[0], m.PointLight)
    assert scene.media[0].box == m.AABB((-2.0, -0.1, -2.0), (2.0, 3.0, 2.0))
    assert scene.shapes[1].material == m.Diffuse()  # default material


def test_bundled_spotlight_fog_loads() -> None:
    scene = load_scene(SPOTLIGHT_FOG)
    assert scene.source == str(SPOTLIGHT_FOG)
    assert Path(scene.base_dir) == SPOTLIGHT_FOG.parent
    assert scene.film == m.Film(256, 256)
    assert scene.render == m.RenderSettings(passes=64, beams_per_pass=10000, radius=0.02,
                                            alpha=0.8, max_bounces=16, seed=1)
    (light,) = scene.lights
    assert isinstance(light, m.SpotLight)
    assert light.cone_angle == 20.0 and light.power == (60.0, 57.0, 50.0)
    (fog,) = scene.media
    assert fog.name == "fog" and fog.g == 0.3 and fog.sigma_s == (0.25, 0.25, 0.25)
    assert [type(s.geometry) for s in scene.shapes] == [m.Quad, m.Sphere]


def test_documented_example_loads_and_prepares(tmp_path: Path) -> None:
    doc = SCENE_FORMAT_DOC.read_text(encoding="utf-8")
    example = doc.split("## Complete example", 1)[1].split("```toml\n", 1)[1].split("```", 1)[0]
    scene = load_scene(write(tmp_path / "example.toml", example))
    assert scene.film == m.Film(320, 240)
    assert scene.render.kernel == "epanechnikov" and scene.render.beams_per_pass == 20000
    assert [light.type for light in scene.lights] == ["spot", "point", "directional"]
    assert scene.lights[1].power == (4.0, 4.0, 4.0)
    assert [md.name for md in scene.media] == ["fog", "smoke"]
    assert scene.media[1].box is None and scene.media[1].sigma_a == (0.1, 0.1, 0.1)
    assert [s.geometry.type for s in scene.shapes] == ["quad", "quad", "sphere", "box"]
    assert scene.shapes[2].interior == "smoke"
    assert scene.shapes[3].material == m.Diffuse()
    prepared = prepare(scene)
    # Smoke inside the glass ball, fog around it and at the point light, vacuum in the
    # pedestal and outside the room.
    ids = prepared.medium_at(np.array([[0.4, 0.45, 0.3], [0.4, 1.2, 0.3], [1.2, 1.8, 1.0],
                                       [-0.9, 0.25, -0.3], [0.0, 1.0, 3.0]]))
    assert list(ids) == [1, 0, 0, VACUUM, VACUUM]
    assert list(prepared.lights.medium) == [0, 0, 0]
    np.testing.assert_allclose(prepared.lights.intensity[0],
                               np.array([60.0, 57.0, 50.0]) / (2 * np.pi * (1 - np.cos(
                                   np.radians(20.0)))))
    np.testing.assert_allclose(prepared.lights.power[2], np.array([1.5, 1.5, 1.7]) * np.pi * 0.09)


def test_spot_intensity_factor_against_blender_at_20_degrees() -> None:
    # The number quoted in docs/scene-format.md: I_beamviz / I_Blender = 2 / (1 - cos θ).
    theta = np.radians(20.0)
    factor = (1 / (2 * np.pi * (1 - np.cos(theta)))) / (1 / (4 * np.pi))
    assert factor == pytest.approx(2 / (1 - np.cos(theta)))
    assert round(factor, 1) == 33.2
    assert "**33.2**" in SCENE_FORMAT_DOC.read_text(encoding="utf-8")


def test_single_number_colour_is_grey() -> None:
    data = base(**{"light.0.power": 5, "medium.0.sigma_a": 0, "medium.0.sigma_s": 0.25,
                   "shape.0.material.albedo": 0.5})
    scene = scene_from_dict(data)
    assert scene.lights[0].power == (5.0, 5.0, 5.0)
    assert scene.media[0].sigma_a == (0.0, 0.0, 0.0)
    assert scene.media[0].sigma_s == (0.25, 0.25, 0.25)
    assert scene.shapes[0].material.albedo == (0.5, 0.5, 0.5)


def test_alpha_one_and_cone_ninety_are_allowed() -> None:
    data = base(**{"render.alpha": 1.0})
    data["light"] = [{"type": "spot", "position": [0, 2, 0], "direction": [0, -1, 0],
                      "cone_angle": 90, "power": 1.0}]
    scene = scene_from_dict(data)
    assert scene.render.alpha == 1.0 and scene.lights[0].cone_angle == 90.0


def test_touching_media_boxes_do_not_overlap() -> None:
    data = base()
    data["medium"].append({"name": "smoke", "type": "homogeneous", "sigma_a": 0, "sigma_s": 1,
                           "box": {"min": [2.0, -0.1, -2.0], "max": [4.0, 3.0, 2.0]}})
    assert [md.name for md in scene_from_dict(data).media] == ["fog", "smoke"]


def test_mesh_shape_loads_and_prepares(tmp_path: Path) -> None:
    write(tmp_path / "tetra.obj", TETRA_OBJ)
    data = base()
    data["medium"].append({"name": "smoke", "type": "homogeneous", "sigma_a": 0.1,
                           "sigma_s": 2.0})
    data["shape"].append({"type": "mesh", "file": "tetra.obj", "translate": [5.0, 0.0, 0.0],
                          "scale": 2.0, "interior": "smoke",
                          "material": {"type": "null"}})
    scene_path = tmp_path / "scene.toml"
    write(scene_path, _toml(data))  # through a file: the mesh is found next to it
    scene = load_scene(scene_path)
    mesh = scene.shapes[2]
    assert mesh.geometry == m.MeshShape(file="tetra.obj", translate=(5.0, 0.0, 0.0),
                                        scale=(2.0, 2.0, 2.0))
    assert mesh.interior == "smoke" and mesh.material == m.NullMaterial()

    prepared = prepare(scene)
    assert prepared.media.names == ("fog", "smoke")
    tris = prepared.triangles[prepared.triangle_surface == 2]
    assert len(tris) == 4
    np.testing.assert_allclose(tris.reshape(-1, 3).min(0), [5.0, 0.0, 0.0])
    np.testing.assert_allclose(tris.reshape(-1, 3).max(0), [7.0, 2.0, 2.0])
    inside, outside, in_fog = prepared.medium_at(
        np.array([[5.2, 0.2, 0.2], [6.5, 1.5, 1.5], [0.0, 1.5, 1.0]]))
    assert (inside, outside, in_fog) == (1, VACUUM, 0)


def test_non_watertight_mesh_cannot_hold_a_medium(tmp_path: Path) -> None:
    write(tmp_path / "open.obj", OPEN_TETRA_OBJ)
    data = base()
    data["medium"].append({"name": "smoke", "type": "homogeneous", "sigma_a": 0.1,
                           "sigma_s": 2.0})
    data["shape"].append({"type": "mesh", "file": "open.obj", "interior": "smoke",
                          "translate": [5.0, 0.0, 0.0]})
    scene = scene_from_dict(data, source="open.toml", base_dir=tmp_path)
    with pytest.raises(SceneError) as info:
        prepare(scene)
    check(info.value, "shape[2].interior", "not watertight", "open.obj", "cannot hold a medium")
    assert info.value.source == "open.toml"


def test_open_mesh_without_interior_is_fine(tmp_path: Path) -> None:
    write(tmp_path / "open.obj", OPEN_TETRA_OBJ)
    data = base()
    data["shape"].append({"type": "mesh", "file": "open.obj", "translate": [5.0, 0.0, 0.0]})
    prepared = prepare(scene_from_dict(data, base_dir=tmp_path))
    assert np.sum(prepared.triangle_surface == 2) == 3


def test_scene_error_is_an_input_error() -> None:
    assert issubclass(SceneError, BeamvizInputError)
    err = SceneError("a.toml", "", "file not found")
    assert str(err) == "a.toml: file not found"


# ---------------------------------------------------------------------------------------------
# Unknown keys


def test_unknown_top_level_key() -> None:
    err = dict_error(base(camra={"fov": 30}))
    check(err, "camra", "unknown key", "known keys here:", "camera", "light", "medium")


def test_lights_instead_of_light_is_an_unknown_key() -> None:
    data = base()
    data["lights"] = data.pop("light")
    check(dict_error(data), "lights", "unknown key")


def test_unknown_nested_key_in_medium() -> None:
    err = dict_error(base(**{"medium.0.sigma_ss": [0.1, 0.1, 0.1]}))
    check(err, "medium[0].sigma_ss", "unknown key", "sigma_s")
    assert str(err).startswith("<dict>: medium[0].sigma_ss: unknown key")


def test_unknown_key_in_material_and_box_tables() -> None:
    check(dict_error(base(**{"shape.0.material.albdo": 0.5})),
          "shape[0].material.albdo", "unknown key", "albedo")
    check(dict_error(base(**{"medium.0.box.centre": [0, 0, 0]})),
          "medium[0].box.centre", "unknown key", "max", "min")


def test_unknown_key_in_shape_and_light() -> None:
    check(dict_error(base(**{"shape.1.radious": 1.0})), "shape[1].radious", "unknown key")
    check(dict_error(base(**{"light.0.colour": 1.0})), "light[0].colour", "unknown key")


@pytest.mark.parametrize(("section", "typo"), [("render", "pases"), ("film", "widht"),
                                               ("camera", "look_to")])
def test_unknown_key_in_settings_sections(section: str, typo: str) -> None:
    err = dict_error(base(**{f"{section}.{typo}": 1}))
    check(err, f"{section}.{typo}", "unknown key")


def test_misspelt_required_key_names_the_misspelling() -> None:
    data = base()
    data["medium"][0]["sigma_ss"] = data["medium"][0].pop("sigma_s")
    err = dict_error(data)
    assert "sigma_ss" in str(err)


def test_missing_required_key() -> None:
    check(dict_error(base(**{"medium.0.sigma_s": ...})), "medium[0].sigma_s", "is required")
    check(dict_error(base(**{"light.0.type": ...})), "light[0].type", "is required")


def test_unknown_type_lists_the_choices() -> None:
    check(dict_error(base(**{"light.0.type": "area"})), "light[0].type",
          "must be one of point, spot, directional", "'area'")
    check(dict_error(base(**{"shape.1.type": "cone"})), "shape[1].type",
          "must be one of quad, sphere, box, mesh")
    check(dict_error(base(**{"shape.0.material.type": "glass"})), "shape[0].material.type",
          "must be one of diffuse, mirror, dielectric, null")
    check(dict_error(base(**{"render.kernel": "gauss"})), "render.kernel",
          "must be one of box, epanechnikov")
    check(dict_error(base(**{"render.beam_width": "wide"})), "render.beam_width",
          "must be one of fixed, adaptive")
    check(dict_error(base(**{"render.beam_width_min": 0.3, "render.beam_width_max": 0.1})),
          "render.beam_width_min", "range [0.3, 0.1] m is empty")
    check(dict_error(base(**{"render.beam_width_max": 1e-3})), "render.beam_width_max",
          "must not exceed beam_width_max")


# ---------------------------------------------------------------------------------------------
# Types and shapes of values


def test_string_where_a_number_is_expected() -> None:
    err = dict_error(base(**{"render.radius": "0.05"}))
    check(err, "render.radius", "must be a number", "a string ('0.05')")


def test_string_inside_a_vector() -> None:
    err = dict_error(base(**{"light.0.position": [0.0, "2", 0.0]}))
    check(err, "light[0].position[1]", "must be a number", "a string ('2')")


def test_boolean_is_not_a_number_or_integer() -> None:
    check(dict_error(base(**{"camera.fov": True})), "camera.fov", "must be a number",
          "a boolean")
    check(dict_error(base(**{"render.passes": True})), "render.passes", "must be an integer")


def test_float_where_an_integer_is_expected() -> None:
    check(dict_error(base(**{"render.passes": 2.5})), "render.passes", "must be an integer",
          "a number (2.5)")


def test_list_of_wrong_length() -> None:
    err = dict_error(base(**{"camera.position": [0.0, 1.0]}))
    check(err, "camera.position", "must be a list of 3 numbers", "a list of 2")
    err = dict_error(base(**{"shape.0.size": [1.0, 2.0, 3.0]}))
    check(err, "shape[0].size", "must be a list of 2 numbers", "a list of 3")


def test_table_where_a_list_is_expected() -> None:
    check(dict_error(base(**{"medium.0.box": [0, 1]})), "medium[0].box", "must be a table")
    check(dict_error(base(light="sun")), "light", "must be an array of tables ([[light]])")


# ---------------------------------------------------------------------------------------------
# Ranges


def test_negative_sigma_s() -> None:
    err = dict_error(base(**{"medium.0.sigma_s": [0.2, -0.1, 0.2]}))
    check(err, "medium[0].sigma_s[1]", "must be ≥ 0", "-0.1")


def test_negative_sigma_a_and_power() -> None:
    check(dict_error(base(**{"medium.0.sigma_a": -1})), "medium[0].sigma_a[0]", "must be ≥ 0")
    check(dict_error(base(**{"light.0.power": [1, 1, -1]})), "light[0].power[2]",
          "must be ≥ 0")


@pytest.mark.parametrize(("g", "phrase"), [(1.0, "must be < 1, got 1"),
                                           (-1.0, "must be > -1, got -1"),
                                           (1.5, "must be < 1, got 1.5")])
def test_g_must_be_inside_open_unit_interval(g: float, phrase: str) -> None:
    check(dict_error(base(**{"medium.0.g": g})), "medium[0].g", phrase)


def test_g_just_inside_is_accepted() -> None:
    assert scene_from_dict(base(**{"medium.0.g": -0.999})).media[0].g == -0.999


def test_albedo_above_one() -> None:
    err = dict_error(base(**{"shape.0.material.albedo": [0.5, 1.2, 0.5]}))
    check(err, "shape[0].material.albedo[1]", "must be ≤ 1", "1.2")


@pytest.mark.parametrize(("alpha", "phrase"), [(0, "must be > 0, got 0"),
                                               (1.5, "must be ≤ 1, got 1.5"),
                                               (-0.5, "must be > 0")])
def test_alpha_outside_zero_one(alpha: float, phrase: str) -> None:
    check(dict_error(base(**{"render.alpha": alpha})), "render.alpha", phrase)


@pytest.mark.parametrize("radius", [0, -0.01])
def test_render_radius_must_be_positive(radius: float) -> None:
    check(dict_error(base(**{"render.radius": radius})), "render.radius", "must be > 0")


@pytest.mark.parametrize("radius", [0, -1.0])
def test_sphere_radius_must_be_positive(radius: float) -> None:
    check(dict_error(base(**{"shape.1.radius": radius})), "shape[1].radius", "must be > 0")


def test_integer_lower_bounds() -> None:
    check(dict_error(base(**{"render.passes": 0})), "render.passes", "must be ≥ 1, got 0")
    check(dict_error(base(**{"render.max_bounces": -1})), "render.max_bounces", "must be ≥ 0")
    check(dict_error(base(**{"film.width": 0})), "film.width", "must be ≥ 1")
    check(dict_error(base(**{"film.height": 20000})), "film.height", "must be ≤ 16384")


@pytest.mark.parametrize(("fov", "phrase"), [(0, "must be > 0"), (180, "must be < 180")])
def test_fov_range(fov: float, phrase: str) -> None:
    check(dict_error(base(**{"camera.fov": fov})), "camera.fov", phrase)


@pytest.mark.parametrize(("angle", "phrase"), [(0, "must be > 0, got 0"),
                                               (120, "must be ≤ 90, got 120")])
def test_spot_cone_angle(angle: float, phrase: str) -> None:
    data = base()
    data["light"] = [{"type": "spot", "position": [0, 2, 0], "direction": [0, -1, 0],
                      "cone_angle": angle, "power": [1, 1, 1]}]
    check(dict_error(data), "light[0].cone_angle", phrase)


def test_spot_direction_must_be_non_zero() -> None:
    data = base()
    data["light"] = [{"type": "spot", "position": [0, 2, 0], "direction": [0, 0, 0],
                      "cone_angle": 20, "power": 1}]
    check(dict_error(data), "light[0].direction", "non-zero vector")


def test_directional_light_needs_its_aperture() -> None:
    data = base()
    data["light"] = [{"type": "directional", "direction": [0, -1, 0], "irradiance": 1.0}]
    check(dict_error(data), "light[0].aperture", "is required")
    data["light"][0]["aperture"] = {"center": [0, 3, 0], "radius": 0}
    check(dict_error(data), "light[0].aperture.radius", "must be > 0")
    data["light"][0]["aperture"] = {"center": [0, 3, 0], "radius": 1, "normal": [0, 1, 0]}
    check(dict_error(data), "light[0].aperture.normal", "unknown key")


def test_medium_box_max_must_exceed_min() -> None:
    err = dict_error(base(**{"medium.0.box.max": [2.0, -0.1, 2.0]}))
    check(err, "medium[0].box.max", "greater than min on every axis")


def test_quad_size_and_tangent() -> None:
    check(dict_error(base(**{"shape.0.size": [1.0, 0.0]})), "shape[0].size",
          "both sides must be > 0")
    check(dict_error(base(**{"shape.0.tangent": [0.0, 2.0, 0.0]})), "shape[0].tangent",
          "must not be parallel to normal")


# ---------------------------------------------------------------------------------------------
# Camera


def test_camera_look_at_equal_to_position() -> None:
    err = dict_error(base(**{"camera.look_at": [0.0, 1.0, 4.0]}))
    check(err, "camera.look_at", "must differ from camera.position")


@pytest.mark.parametrize("up", [[0.0, 0.0, -1.0], [0.0, 0.0, 3.0]])
def test_camera_up_parallel_to_view(up: list[float]) -> None:
    err = dict_error(base(**{"camera.up": up}))
    check(err, "camera.up", "must not be parallel to the view direction")


def test_camera_up_zero() -> None:
    check(dict_error(base(**{"camera.up": [0, 0, 0]})), "camera.up", "non-zero vector")


# ---------------------------------------------------------------------------------------------
# Meshes


def test_missing_mesh_file(tmp_path: Path) -> None:
    data = base()
    data["shape"].append({"type": "mesh", "file": "missing.obj"})
    err = dict_error(data, source="scene.toml", base_dir=tmp_path)
    check(err, "shape[2].file", "mesh file not found", str(tmp_path / "missing.obj"))
    assert str(err).startswith("scene.toml: shape[2].file: ")


def test_mesh_path_is_relative_to_the_scene_file(tmp_path: Path) -> None:
    (tmp_path / "meshes").mkdir()
    write(tmp_path / "meshes" / "tetra.obj", TETRA_OBJ)
    text = SPOTLIGHT_FOG.read_text(encoding="utf-8") + (
        '\n[[shape]]\ntype = "mesh"\nfile = "meshes/tetra.obj"\n')
    scene = load_scene(write(tmp_path / "scene.toml", text))
    assert scene.shapes[-1].geometry.file == "meshes/tetra.obj"
    # The same file read from another folder does not find the mesh.
    other = tmp_path / "elsewhere"
    other.mkdir()
    err = file_error(write(other / "scene.toml", text))
    check(err, "shape[2].file", "mesh file not found")
    assert err.source == str(other / "scene.toml")


@pytest.mark.parametrize("name", ["tetra.stl", "tetra", "tetra.obj.bak"])
def test_mesh_with_wrong_suffix(tmp_path: Path, name: str) -> None:
    write(tmp_path / name, TETRA_OBJ)
    data = base()
    data["shape"].append({"type": "mesh", "file": name})
    err = dict_error(data, base_dir=tmp_path)
    check(err, "shape[2].file", "must be an OBJ or PLY file", repr(name))


def test_mesh_scale_must_be_non_zero(tmp_path: Path) -> None:
    write(tmp_path / "tetra.obj", TETRA_OBJ)
    data = base()
    data["shape"].append({"type": "mesh", "file": "tetra.obj", "scale": [1.0, 0.0, 1.0]})
    check(dict_error(data, base_dir=tmp_path), "shape[2].scale", "non-zero on every axis")


# ---------------------------------------------------------------------------------------------
# Media and cross references


def _smoke(**extra: Any) -> dict[str, Any]:
    return {"name": "smoke", "type": "homogeneous", "sigma_a": 0.0, "sigma_s": 1.0, **extra}


def test_interior_names_an_undefined_medium() -> None:
    err = dict_error(base(**{"shape.1.interior": "smoke"}))
    check(err, "shape[1].interior", "no medium is named 'smoke'", "media: fog")


def test_interior_with_no_media_at_all() -> None:
    err = dict_error(base(**{"medium": ..., "shape.1.interior": "smoke"}))
    check(err, "shape[1].interior", "no medium is named 'smoke'", "none defined")


def test_medium_with_neither_box_nor_interior() -> None:
    data = base()
    data["medium"].append(_smoke())
    err = dict_error(data)
    check(err, "medium[1].box", "'smoke' has no box and no shape names it as interior",
          "interior = 'smoke'")


def test_medium_with_box_and_shape_interior() -> None:
    err = dict_error(base(**{"shape.1.interior": "fog"}))
    check(err, "shape[1].interior", "'fog' already has a box", "not both")


def test_duplicate_medium_names() -> None:
    data = base()
    data["medium"].append(_smoke(name="fog", box={"min": [5, 5, 5], "max": [6, 6, 6]}))
    err = dict_error(data)
    check(err, "medium[1].name", "duplicate medium name 'fog'", "also medium[0]")


def test_overlapping_medium_boxes() -> None:
    data = base()
    data["medium"].append(_smoke(box={"min": [1.0, 1.0, 1.0], "max": [3.0, 3.0, 3.0]}))
    err = dict_error(data)
    check(err, "medium[1].box", "overlaps the box of medium[0]", "must not overlap")


def test_nested_medium_boxes_overlap_too() -> None:
    data = base()
    data["medium"].append(_smoke(box={"min": [-0.5, 0.5, -0.5], "max": [0.5, 1.5, 0.5]}))
    check(dict_error(data), "medium[1].box", "overlaps the box of medium[0]")


def test_interior_on_a_quad() -> None:
    data = base(**{"shape.0.interior": "smoke"})
    data["medium"].append(_smoke())
    err = dict_error(data)
    check(err, "shape[0].interior", "a quad is not closed", "sphere, box and mesh")


def test_sphere_interior_is_accepted() -> None:
    data = base(**{"shape.1.interior": "smoke", "shape.1.material": {"type": "null"}})
    data["medium"].append(_smoke())
    scene = scene_from_dict(data)
    assert scene.shapes[1].interior == "smoke" and scene.media[1].box is None


def test_no_light() -> None:
    check(dict_error(base(light=[])), "light", "the scene has no light", "[[light]]")
    check(dict_error(base(light=...)), "light", "the scene has no light")


# ---------------------------------------------------------------------------------------------
# File-level errors (load_scene)


def test_toml_nan_and_inf_are_refused(tmp_path: Path) -> None:
    text = SPOTLIGHT_FOG.read_text(encoding="utf-8")
    nan_g = write(tmp_path / "nan.toml", text.replace("g = 0.3", "g = nan"))
    check(file_error(nan_g), "medium[0].g", "must be finite", "nan")
    inf_power = write(tmp_path / "inf.toml",
                      text.replace("power = [60.0, 57.0, 50.0]", "power = [60.0, inf, 50.0]"))
    check(file_error(inf_power), "light[0].power[1]", "must be finite", "inf")
    neg_inf = write(tmp_path / "neginf.toml", text.replace("radius = 0.02", "radius = -inf"))
    check(file_error(neg_inf), "render.radius", "must be finite")


def test_nan_in_a_dict_is_refused() -> None:
    check(dict_error(base(**{"camera.fov": float("nan")})), "camera.fov", "must be finite")


def test_invalid_toml(tmp_path: Path) -> None:
    path = write(tmp_path / "broken.toml", "[film]\nwidth = = 3\n")
    err = file_error(path)
    check(err, "", "invalid TOML")
    assert err.source == str(path)
    assert str(err).startswith(f"{path}: invalid TOML: ")
    assert "line 2" in str(err)  # tomllib's position survives


def test_non_utf8_bytes(tmp_path: Path) -> None:
    path = write(tmp_path / "latin1.toml", "# caf\xe9\n[film]\nwidth = 8\n".encode("latin-1"))
    err = file_error(path)
    check(err, "", "not UTF-8 text", "byte 5")
    assert str(err).startswith(f"{path}: not UTF-8")


def test_file_that_does_not_exist(tmp_path: Path) -> None:
    path = tmp_path / "nope.toml"
    err = file_error(path)
    check(err, "", "file not found")
    assert str(err) == f"{path}: file not found"


def test_folder_instead_of_file(tmp_path: Path) -> None:
    err = file_error(tmp_path)
    check(err, "", "cannot read the file")


def test_file_errors_carry_the_file_name(tmp_path: Path) -> None:
    path = write(tmp_path / "typo.toml",
                 SPOTLIGHT_FOG.read_text(encoding="utf-8").replace("sigma_s =", "sigma_ss ="))
    err = file_error(path)
    assert err.source == str(path)
    assert str(err).startswith(f"{path}: medium[0].")


# ---------------------------------------------------------------------------------------------
# A tiny TOML writer for the dicts above (tomllib cannot write).


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int | float):
        return repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {_toml_value(x)}" for k, x in v.items()) + " }"
    raise TypeError(type(v))


def _toml(data: dict[str, Any]) -> str:
    lines = []
    for name, value in data.items():
        if isinstance(value, dict):
            lines.append(f"[{name}]")
            lines += [f"{k} = {_toml_value(x)}" for k, x in value.items()]
        else:
            for item in value:
                lines.append(f"[[{name}]]")
                lines += [f"{k} = {_toml_value(x)}" for k, x in item.items()]
        lines.append("")
    return "\n".join(lines)


def test_toml_writer_round_trips() -> None:
    assert tomllib.loads(_toml(BASE)) == BASE
