"""`beamviz import`: Mitsuba 3 XML -> beamviz scene.

The round trip beamviz -> Mitsuba (accuracy/mitsuba_scene.convert, written as XML by
accuracy/mitsuba_xml) -> beamviz must give the same scene: the same camera rays, lights,
media (grids included), materials and triangles. Render settings that only beamviz has
(passes, radius, ...) are not in a Mitsuba file and are not compared. Hand-written XML
checks the unit conversions against the formulas in docs/scene-format.md, and that every
unsupported element is one error line naming it, or a warning with --lenient.
"""

from __future__ import annotations

import math
import re
import shutil
import tomllib
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import trimesh

from beamviz.accuracy.mitsuba_scene import convert
from beamviz.accuracy.mitsuba_xml import write_xml
from beamviz.errors import SceneError
from beamviz.scene import model as m
from beamviz.scene.load import load_scene, scene_from_dict
from beamviz.scene.mitsuba_import import import_scene, scene_data
from beamviz.scene.prepare import prepare
from tests.scenes import with_changes
from tests.unit.test_cli_errors import assert_clean_error, run_cli

REPO = Path(__file__).resolve().parents[2]
SCENES = REPO / "scenes"
# A point light, a thin lens, a shape-bounded medium and a dielectric, which no bundled scene
# without a directional light (Mitsuba has no aperture for one) holds.
FOG = tomllib.loads((SCENES / "spotlight_fog.toml").read_text(encoding="utf-8"))
SMOKE_BALL = with_changes(
    FOG,
    **{"light": [*FOG["light"], {"type": "point", "position": [0.5, 2.0, 0.5],
                                 "power": [3.0, 2.0, 1.0]}],
       "medium": [*FOG["medium"], {"name": "smoke", "type": "homogeneous",
                                   "sigma_a": [0.3, 0.2, 0.1], "sigma_s": [1.0, 1.5, 2.0],
                                   "g": -0.2}],
       "shape.1.interior": "smoke", "shape.1.material": {"type": "dielectric", "ior": 1.33},
       "camera.lens_radius": 0.05, "camera.focus_distance": 3.5})


def _corners(tris: np.ndarray) -> np.ndarray:
    """Triangles as an order-free array: corners sorted in each, then the triangles."""
    tris = np.round(np.asarray(tris, float), 5)
    each = np.array([sorted(map(tuple, t)) for t in tris]).reshape(len(tris), 9)
    return each[np.lexsort(each.T[::-1])]


def _unit(v) -> np.ndarray:
    return np.asarray(v, float) / np.linalg.norm(v)


def assert_same_scene(a: m.Scene, b: m.Scene) -> None:
    pa, pb = prepare(a), prepare(b)
    assert a.film == b.film
    assert a.render.max_bounces == b.render.max_bounces
    np.testing.assert_allclose(pb.camera.position, pa.camera.position, atol=1e-9)
    np.testing.assert_allclose(pb.camera.pixel_directions(), pa.camera.pixel_directions(),
                               atol=1e-9)
    assert a.camera.lens_radius == pytest.approx(b.camera.lens_radius)
    if a.camera.lens_radius > 0:
        assert pb.camera.focus_distance == pytest.approx(pa.camera.focus_distance)
    assert [type(x) for x in a.lights] == [type(x) for x in b.lights]
    for la, lb in zip(a.lights, b.lights, strict=True):
        np.testing.assert_allclose(lb.position, la.position, atol=1e-9)
        np.testing.assert_allclose(lb.power, la.power, rtol=1e-9)
        if isinstance(la, m.SpotLight):
            np.testing.assert_allclose(_unit(lb.direction), _unit(la.direction), atol=1e-9)
            assert lb.cone_angle == pytest.approx(la.cone_angle)
    assert [x.type for x in a.media] == [x.type for x in b.media]
    ma, mb = pa.media, pb.media
    for name in ("sigma_a", "sigma_s", "g", "bound_min", "bound_max"):
        np.testing.assert_allclose(getattr(mb, name), getattr(ma, name), atol=1e-9, err_msg=name)
    for ga, gb in zip(ma.grids, mb.grids, strict=True):
        assert (ga is None) == (gb is None)
        if ga is not None:
            np.testing.assert_array_equal(gb, ga)
    for x, y in zip(a.media, b.media, strict=True):
        assert (x.box is None) == (y.box is None)
    assert len(a.shapes) == len(b.shapes)
    names_a = {md.name: i for i, md in enumerate(a.media)}
    names_b = {md.name: i for i, md in enumerate(b.media)}
    for i, (sa, sb) in enumerate(zip(a.shapes, b.shapes, strict=True)):
        assert type(sa.material) is type(sb.material), i
        if isinstance(sa.material, m.Diffuse):
            np.testing.assert_allclose(sb.material.albedo, sa.material.albedo, atol=1e-12)
        if isinstance(sa.material, m.Dielectric):
            assert sb.material.ior == pytest.approx(sa.material.ior)
        assert names_a.get(sa.interior) == names_b.get(sb.interior), i
        ta = pa.triangles[pa.triangle_surface == i]
        tb = pb.triangles[pb.triangle_surface == i]
        np.testing.assert_allclose(_corners(tb), _corners(ta), atol=2e-5, err_msg=f"shape {i}")


def round_trip(scene: m.Scene, work: Path) -> m.Scene:
    xml = write_xml(convert(prepare(scene), allow_mismatch=True), work / "scene.xml")
    return import_scene(xml, work / "back.toml")


@pytest.mark.parametrize("name", ["spotlight_fog", "smoke_shaft", "caustic_box", "disco",
                                  "flashlights", "smoke_ball"])
def test_round_trip_through_mitsuba_gives_the_same_scene(name: str, tmp_path: Path) -> None:
    if name == "smoke_ball":
        scene = scene_from_dict(SMOKE_BALL, source=name, base_dir=SCENES)
    else:
        scene = load_scene(SCENES / f"{name}.toml")
    back = round_trip(scene, tmp_path)
    assert_same_scene(scene, back)
    written = load_scene(tmp_path / "back.toml")  # the file holds the scene returned
    assert written == replace(back, source=written.source)


def test_mitsuba_reads_the_xml_written(tmp_path: Path) -> None:
    mi = pytest.importorskip("mitsuba")
    mi.set_variant("scalar_rgb")
    spec = convert(prepare(load_scene(SCENES / "smoke_shaft.toml")))
    from_xml = mi.load_file(str(write_xml(spec, tmp_path / "scene.xml")))
    from_dict = spec.load(tmp_path)
    assert len(from_xml.shapes()) == len(from_dict.shapes())
    assert len(from_xml.emitters()) == len(from_dict.emitters())
    np.testing.assert_allclose(from_xml.bbox().min, from_dict.bbox().min)
    np.testing.assert_allclose(from_xml.bbox().max, from_dict.bbox().max)


# ---------------------------------------------------------------------------------------------
# Hand-written scenes

SENSOR = """<sensor type="perspective">
  <float name="fov" value="$fov"/>
  <transform name="to_world"><lookat origin="0, 1, 4" target="0, 1, 0" up="0, 1, 0"/></transform>
  <film type="hdrfilm"><integer name="width" value="64"/><integer name="height" value="32"/></film>
</sensor>"""


def xml_scene(folder: Path, body: str, *, sensor: str = SENSOR) -> Path:
    path = folder / "scene.xml"
    path.write_text(f'<scene version="3.0.0">\n<default name="fov" value="60"/>\n{sensor}\n'
                    f"{body}\n</scene>\n", encoding="utf-8")
    return path


def data_of(folder: Path, body: str, **kwargs: Any) -> dict[str, Any]:
    return scene_data(xml_scene(folder, body), folder, **kwargs)[0]


POINT = '<emitter type="point"><point name="position" value="0, 2, 0"/>' \
        '<rgb name="intensity" value="1, 2, 3"/></emitter>'


def test_units_follow_the_scene_format(tmp_path: Path) -> None:
    data = data_of(tmp_path, POINT + """
<emitter type="spot"><transform name="to_world"><lookat origin="1, 2, 0" target="1, 0, 0"
  up="1, 0, 0"/></transform><float name="cutoff_angle" value="30"/>
  <float name="beam_width" value="30"/><rgb name="intensity" value="2"/></emitter>
<medium type="homogeneous" id="fog"><rgb name="sigma_t" value="0.5, 1, 1"/>
  <rgb name="albedo" value="0.8, 0.6, 0.4"/><float name="scale" value="2"/>
  <phase type="hg"><float name="g" value="0.4"/></phase></medium>
<shape type="cube"><bsdf type="null"/><ref name="interior" id="fog"/>
  <transform name="to_world"><scale value="2, 1, 2"/><translate y="1"/></transform></shape>
<shape type="rectangle"><transform name="to_world"><scale x="3" y="2"/>
  <rotate x="1" angle="-90"/></transform>
  <bsdf type="twosided"><bsdf type="diffuse"><rgb name="reflectance" value="0.2, 0.3, 0.4"/>
  </bsdf></bsdf></shape>
<shape type="sphere"><point name="center" value="0, 1, 0"/><float name="radius" value="0.5"/>
  <bsdf type="dielectric"><float name="int_ior" value="1.5"/><string name="ext_ior"
  value="water"/></bsdf></shape>
<shape type="sphere"><transform name="to_world"><scale value="0.25"/>
  <translate value="1, 1, 1"/></transform><bsdf type="conductor"/></shape>""")
    assert data["film"] == {"width": 64, "height": 32}
    # fov is along x by default in Mitsuba; beamviz's is vertical: tan(fy/2) = tan(fx/2)·H/W.
    assert data["camera"]["fov"] == pytest.approx(
        math.degrees(2 * math.atan(math.tan(math.radians(30)) * 32 / 64)))
    point, spot = data["light"]
    assert point["power"] == pytest.approx([4 * math.pi * i for i in (1, 2, 3)])  # Φ = 4π I
    assert spot["power"] == pytest.approx([2 * 2 * math.pi * (1 - math.cos(math.radians(30)))] * 3)
    assert spot["direction"] == pytest.approx([0, -1, 0]) and spot["cone_angle"] == 30
    (fog,) = data["medium"]
    assert fog["sigma_s"] == pytest.approx([0.8, 1.2, 0.8])  # albedo · scale · sigma_t
    assert fog["sigma_a"] == pytest.approx([0.2, 0.8, 1.2])
    assert fog["g"] == 0.4
    assert fog["box"] == {"min": [-2.0, 0.0, -2.0], "max": [2.0, 2.0, 2.0]}  # the null cube
    quad, glass, ball = data["shape"]
    assert quad["normal"] == pytest.approx([0, 1, 0]) and quad["size"] == [6.0, 4.0]
    assert quad["material"] == {"type": "diffuse", "albedo": [0.2, 0.3, 0.4]}
    assert glass["material"]["ior"] == pytest.approx(1.5 / 1.3330)
    assert ball == {"type": "sphere", "center": [1.0, 1.0, 1.0], "radius": 0.25,
                    "material": {"type": "mirror"}}


def test_mesh_transform_is_scale_rotate_translate(tmp_path: Path) -> None:
    shutil.copy(SCENES / "meshes" / "disco_ball.obj", tmp_path / "ball.obj")
    steps = '<scale x="1" y="2" z="0.5"/><rotate y="1" angle="30"/><rotate x="1" angle="45"/>' \
            '<rotate value="0.3, 0.4, 1" angle="-70"/><translate value="1, -2, 3"/>'
    xml = xml_scene(tmp_path, POINT + '<shape type="obj"><string name="filename" '
                    f'value="ball.obj"/><transform name="to_world">{steps}</transform></shape>')
    scene = import_scene(xml, tmp_path / "scene.toml")
    # The matrix Mitsuba builds from those steps, composed independently.
    rot = trimesh.transformations.rotation_matrix
    matrix = (trimesh.transformations.translation_matrix([1, -2, 3])
              @ rot(math.radians(-70), [0.3, 0.4, 1]) @ rot(math.radians(45), [1, 0, 0])
              @ rot(math.radians(30), [0, 1, 0]) @ np.diag([1, 2, 0.5, 1]))
    mesh = trimesh.load(tmp_path / "ball.obj", force="mesh")
    expected = trimesh.transform_points(mesh.vertices, matrix)[mesh.faces]
    prepared = prepare(scene)
    np.testing.assert_allclose(_corners(prepared.triangles), _corners(expected), atol=2e-5)


def test_directional_light_gets_an_aperture_over_every_shape(tmp_path: Path) -> None:
    data = data_of(tmp_path, """<emitter type="directional"><vector name="direction"
  value="0, -1, -1"/><rgb name="irradiance" value="3"/></emitter>
<shape type="cube"><transform name="to_world"><translate value="5, 0, 0"/></transform></shape>
<shape type="sphere"><float name="radius" value="2"/></shape>""")
    (light,) = data["light"]
    scene = scene_from_dict(data)
    corners = prepare(scene).triangles.reshape(-1, 3)
    d = _unit(light["direction"])
    offset = corners - np.asarray(light["aperture"]["center"])
    assert (offset @ d > 0).all()  # every shape downstream of the disk
    across = np.linalg.norm(offset - np.outer(offset @ d, d), axis=1)
    assert across.max() <= light["aperture"]["radius"]  # and inside its cylinder


@pytest.mark.parametrize(("body", "where", "phrase"), [
    ('<emitter type="envmap"><string name="filename" value="sky.exr"/></emitter>',
     "emitter[1]", '<emitter type="envmap"> is not supported; beamviz imports point, spot'),
    ('<shape type="serialized"/>', "shape[0]", '<shape type="serialized"> is not supported'),
    ('<shape type="sphere"><emitter type="area"/></shape>', "shape[0]", "an area light"),
    ('<shape type="sphere"><bsdf type="roughplastic"/></shape>', "shape[0].bsdf",
     "a 'roughplastic' bsdf"),
    ('<shape type="sphere"><bsdf type="diffuse"><texture type="bitmap" name="reflectance"/>'
     '</bsdf></shape>', "shape[0].bsdf.reflectance", "a <texture> is not a colour"),
    ('<emitter type="spot"><rgb name="intensity" value="1"/></emitter>',
     "emitter[1].beam_width", "beamviz's spot has a hard edge"),
    ('<shape type="sphere"><boolean name="flip_uv" value="true"/></shape>',
     "shape[0].flip_uv", "property 'flip_uv' of a sphere shape has no beamviz equivalent"),
    ('<medium type="homogeneous" id="m"><phase type="rayleigh"/></medium>'
     '<shape type="sphere"><ref name="interior" id="m"/></shape>', "medium[0]#m.phase",
     "a 'rayleigh' phase function"),
    ('<texture type="checkerboard" id="t"/>', "texture[0]#t", "<texture type=\"checkerboard\">"),
])
def test_unsupported_elements_are_named(tmp_path: Path, body: str, where: str,
                                        phrase: str) -> None:
    with pytest.raises(SceneError) as err:
        data_of(tmp_path, POINT + body)
    assert err.value.key == where
    assert phrase in err.value.problem and "--lenient" in err.value.problem
    assert "\n" not in str(err.value)
    _, _, warnings = scene_data(tmp_path / "scene.xml", tmp_path, lenient=True)
    assert [w for w in warnings if f": {where}: " in w and phrase in w]


def test_cli_refuses_with_one_line_and_writes_nothing(tmp_path: Path) -> None:
    xml = xml_scene(tmp_path, POINT + '<emitter type="envmap"/>')
    out = tmp_path / "out"
    out.mkdir()
    proc = run_cli("import", xml, "-o", out / "scene.toml", cwd=tmp_path)
    assert_clean_error(proc, f"{xml}: emitter[1]: <emitter type=\"envmap\"> is not supported")
    assert list(out.iterdir()) == []
    proc = run_cli("import", xml, "-o", out / "scene.toml", "--lenient", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr.splitlines() == [
        f"beamviz: {xml}: emitter[1]: <emitter type=\"envmap\"> is not supported; beamviz "
        "imports point, spot, directional; skipped"]
    assert len(load_scene(out / "scene.toml").lights) == 1


HOSTILE_VALUES = ["nan", "inf", "-1", "0", "", "abc", "1e400", "0, 0, 0", "1, 2", "none",
                  "$missing", "-1e308, 1e308, 0"]


def test_hostile_attributes_are_scene_errors(tmp_path: Path) -> None:
    """Every attribute of a hand-written scene replaced by hostile values, one at a time:
    the import succeeds or raises SceneError, never anything else (with numpy raising on
    floating-point errors, as in every test)."""
    source = xml_scene(tmp_path, POINT + """
<emitter type="directional"><vector name="direction" value="0, -1, 0"/>
  <rgb name="irradiance" value="1"/></emitter>
<medium type="homogeneous" id="fog"><rgb name="sigma_t" value="1"/><float name="scale" value="2"/>
  <phase type="hg"><float name="g" value="0.4"/></phase></medium>
<shape type="cube"><bsdf type="null"/><ref name="interior" id="fog"/><transform name="to_world">
  <scale value="2"/><rotate y="1" angle="0"/><translate y="1"/></transform></shape>
<shape type="rectangle"><transform name="to_world"><matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
  </transform><bsdf type="twosided"><bsdf type="dielectric"><float name="int_ior" value="1.4"/>
  </bsdf></bsdf></shape>""").read_text(encoding="utf-8")
    attributes = [(mt.start(1), mt.end(1)) for mt in re.finditer(r'="([^"]*)"', source)]
    outcomes = {"loaded": 0, "refused": 0}
    for k, (start, end) in enumerate(attributes):
        value = HOSTILE_VALUES[k % len(HOSTILE_VALUES)]
        xml = tmp_path / "hostile.xml"
        xml.write_text(source[:start] + value + source[end:], encoding="utf-8")
        try:
            import_scene(xml, tmp_path / "out.toml", warn=lambda line: None)
            outcomes["loaded"] += 1
        except SceneError as err:
            assert "\n" not in str(err)
            outcomes["refused"] += 1
    assert outcomes["refused"] > 0 and sum(outcomes.values()) == len(attributes)
