"""Broken and hostile scene inputs, generated: the loader raises `SceneError` and nothing else.

Starting from the bundled spotlight_fog scene, hypothesis replaces leaves with values of other
types (NaN, ±inf, huge integers, strings, tables), makes lists the wrong length or 10^5 long,
adds unknown keys, drops keys, nests 10^4 deep, points meshes outside the scene folder and
feeds bytes that are not UTF-8 or not text at all. `load_scene` / `scene_from_dict` must
accept the scene or raise `SceneError`, never another exception and never hang; through the
real command line the same inputs exit 2 with one stderr line. Mesh files are data: an OBJ or
PLY holding Python or pickle payloads is read as geometry or refused, never executed.

Budgets are fixed and the search derandomized, so CI runs the same examples every time.
"""

from __future__ import annotations

import contextlib
import math
import os
import pickle
import re
import signal
import tomllib
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, event, example, given, settings
from hypothesis import strategies as st
from hypothesis.control import currently_in_test_context

from beamviz.errors import SceneError
from beamviz.scene import model as m
from beamviz.scene.load import load_scene, scene_from_dict
from beamviz.scene.prepare import prepare
from tests.unit.test_cli_errors import SPOTLIGHT_FOG, TINY, assert_clean_error, run_cli

BASE_TEXT = SPOTLIGHT_FOG.read_text(encoding="utf-8")
BASE: dict[str, Any] = tomllib.loads(BASE_TEXT)
HANG_S = 10  # no single load may take this long
FAST = settings(max_examples=500, deadline=None, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
FEW = settings(FAST, max_examples=60)
CLI = settings(FAST, max_examples=4)

# ---------------------------------------------------------------------------------------------
# A TOML writer (inline tables only: every value fits on its key's line)


def _toml_string(text: str) -> str:
    out = []
    for ch in text:
        if ch in '"\\':
            out.append("\\" + ch)
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04X}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return _toml_string(value)
    if isinstance(value, list | tuple):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    if isinstance(value, Mapping):
        return "{" + ", ".join(f"{_toml_string(k)} = {toml_value(v)}"
                               for k, v in value.items()) + "}"
    raise TypeError(f"TOML cannot hold {type(value).__name__}")


def to_toml(data: Mapping[str, Any]) -> str:
    return "".join(f"{_toml_string(k)} = {toml_value(v)}\n" for k, v in data.items())


def same(a: Any, b: Any) -> bool:
    """Structural equality where NaN equals NaN (and int/float stay distinct)."""
    if type(a) is not type(b):
        return False
    if isinstance(a, float):
        return a == b or (math.isnan(a) and math.isnan(b))
    if isinstance(a, list):
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(same(a[k], b[k]) for k in a)
    return a == b


# ---------------------------------------------------------------------------------------------
# Paths into the base scene and copy-on-write edits


def _paths(obj: Any, prefix: tuple = ()) -> Iterator[tuple]:
    """Every position in the tree: leaves and the lists and tables above them."""
    if prefix:
        yield prefix
    if isinstance(obj, dict):
        for k, v in obj.items():
            yield from _paths(v, (*prefix, k))
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            yield from _paths(v, (*prefix, i))


def _tables(obj: Any, prefix: tuple = ()) -> Iterator[tuple]:
    if isinstance(obj, dict):
        yield prefix
        for k, v in obj.items():
            yield from _tables(v, (*prefix, k))
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            yield from _tables(v, (*prefix, i))


ALL_PATHS = list(_paths(BASE))
TABLE_PATHS = list(_tables(BASE))


def get(data: Any, path: tuple) -> Any:
    for step in path:
        data = data[step]
    return data


def edit(data: Any, path: tuple, fn) -> Any:
    """A copy of `data` with the node at `path` replaced by fn(node); only the containers on
    the way are copied (values may be too deep for copy.deepcopy)."""
    if not path:
        return fn(data)
    head, rest = path[0], path[1:]
    copy = list(data) if isinstance(data, list) else dict(data)
    copy[head] = edit(data[head], rest, fn)
    return copy


def loader_key(path: tuple) -> str:
    """The loader's spelling of a path: ``medium[0].box``."""
    out = ""
    for step in path:
        out += f"[{step}]" if isinstance(step, int) else (f".{step}" if out else step)
    return out


# ---------------------------------------------------------------------------------------------
# Strategies

HUGE_INT = 10**400  # beyond float range; TOML parsers take it, float() cannot

floats = st.floats(allow_nan=True, allow_infinity=True)
scalars = st.one_of(
    st.text(max_size=12),
    st.booleans(),
    floats,
    # Integers as large as a float can hold (larger ones: the xfail tests below).
    st.integers(min_value=-(2**1000), max_value=2**1000),
    st.sampled_from([0, -1, 1, 2**31, 2**63, -(2**63) - 1, 2**64, 10**300, -0.0, 5e-324,
                     1e308, -1e308, "", "nan", "1.0", "\x00", "fog", "spot", "mesh"]),
)
values = st.recursive(
    scalars,
    lambda inner: st.lists(inner, max_size=5) | st.dictionaries(st.text(max_size=6), inner,
                                                               max_size=3),
    max_leaves=8,
)
hostile = st.one_of(
    values,
    st.lists(floats, max_size=7),  # vectors of the wrong length (or right length, bad values)
    st.lists(st.integers(-3, 3), min_size=2, max_size=4),
    st.sampled_from([[1.0] * 10**5, list(range(10**5)), [{}] * 10**5, [[]] * 10**5, {}, [],
                     [[0.0, 0.0, 0.0]], {"min": [0, 0, 0]}]),
)


@st.composite
def mutated(draw) -> dict[str, Any]:
    """The base scene with one position replaced by a hostile value."""
    path = draw(st.sampled_from(ALL_PATHS))
    value = draw(hostile)
    return edit(BASE, path, lambda _: value)


class Hang(Exception):  # noqa: N818 - the name is the message
    pass


@contextlib.contextmanager
def time_limit(seconds: float) -> Iterator[None]:
    """Raise `Hang` (not a SceneError) if the block runs longer than `seconds`."""
    def on_alarm(signum, frame):
        raise Hang(f"took more than {seconds} s")

    previous = signal.signal(signal.SIGALRM, on_alarm)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def outcome(build) -> m.Scene | SceneError:
    """The scene, or the SceneError; any other exception (or a hang) fails the test."""
    with time_limit(HANG_S):
        try:
            result = build()
        except SceneError as err:
            _event("SceneError: " + re.sub(r"\d+", "N", re.split("[,'\"(:]", err.problem)[0]))
            return err
    _event(f"accepted: {type(result).__name__}")
    return result


def _event(text: str) -> None:
    """Tally outcomes for ``--hypothesis-show-statistics``."""
    if currently_in_test_context():
        event(text)


@pytest.fixture(scope="module")
def folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("hostile")


def load_text(folder: Path, text: str | bytes, name: str = "scene.toml") -> m.Scene | SceneError:
    path = folder / name
    if isinstance(text, str):
        text = text.encode("utf-8")
    path.write_bytes(text)
    return outcome(lambda: load_scene(path))


# ---------------------------------------------------------------------------------------------
# Leaves of the wrong type and value, lists of the wrong length


def test_the_writer_round_trips_the_base_scene() -> None:
    assert same(tomllib.loads(to_toml(BASE)), BASE)
    assert isinstance(scene_from_dict(tomllib.loads(to_toml(BASE))), m.Scene)


@FAST
@given(mutated())
def test_mutated_dict_raises_only_scene_error(data: dict[str, Any]) -> None:
    result = outcome(lambda: scene_from_dict(data, source="mutated.toml"))
    if isinstance(result, SceneError):
        assert str(result).startswith("mutated.toml")
        assert "\n" not in str(result)


@FEW
@given(mutated())
def test_mutated_toml_file_behaves_like_the_dict(folder: Path, data: dict[str, Any]) -> None:
    text = to_toml(data)
    assert same(tomllib.loads(text), data)  # the file holds exactly the dict
    from_file = load_text(folder, text)
    from_dict = outcome(lambda: scene_from_dict(data, source=str(folder / "scene.toml"),
                                                base_dir=folder))
    assert type(from_file) is type(from_dict)
    if isinstance(from_file, SceneError):
        assert (from_file.key, from_file.problem) == (from_dict.key, from_dict.problem)
    else:
        assert from_file == from_dict


# Generated keys that could be real ones (lower-case identifiers) get a prefix no key has;
# the rest (capitals, spaces, dots, quotes, non-ASCII, "") can never be real keys.
unknown_keys = st.text(max_size=10).map(
    lambda k: f"not_a_key_{k}" if re.fullmatch(r"[a-z0-9_]+", k) else k)


@FAST
@given(st.sampled_from(TABLE_PATHS), unknown_keys, values)
def test_unknown_key_is_named(table: tuple, key: str, value: Any) -> None:
    data = edit(BASE, table, lambda t: {**t, key: value})
    err = outcome(lambda: scene_from_dict(data))
    assert isinstance(err, SceneError)
    assert err.key == (f"{loader_key(table)}.{key}" if table else key)
    assert err.problem.startswith("unknown key")


# What docs/scene-format.md gives each optional key of the base scene when it is left out:
# leaves by their value, tables by the empty table (whose keys then take the defaults above).
DOCUMENTED_DEFAULTS: dict[tuple, Any] = {
    ("film", "width"): 256, ("film", "height"): 256,
    ("camera", "position"): [0.0, 1.0, 4.0], ("camera", "look_at"): [0.0, 1.0, 0.0],
    ("camera", "up"): [0.0, 1.0, 0.0], ("camera", "fov"): 40.0,
    ("render", "passes"): 64, ("render", "beams_per_pass"): 10000, ("render", "radius"): 0.02,
    ("render", "alpha"): 0.8, ("render", "max_bounces"): 16, ("render", "seed"): 1,
    ("medium", 0, "g"): 0.0,
    ("shape", 0, "normal"): [0.0, 1.0, 0.0],
    ("shape", 0, "material", "albedo"): [0.8, 0.8, 0.8],
    ("shape", 1, "material", "albedo"): [0.8, 0.8, 0.8],
    ("film",): {}, ("camera",): {}, ("render",): {}, ("medium",): [], ("shape",): [],
    ("shape", 0, "material"): {"type": "diffuse"}, ("shape", 1, "material"): {"type": "diffuse"},
}
# Required keys whose absence is reported with a problem other than "is required".
MISSING_PROBLEM = {
    ("light",): "the scene has no light; add a [[light]] table",
    ("medium", 0, "box"): "medium 'fog' has no box and no shape names it as interior; give "
                          "it a box or set interior = 'fog' on a closed shape",
}
KEY_PATHS = [p for p in ALL_PATHS if not isinstance(p[-1], int)]


def _without(path: tuple) -> dict[str, Any]:
    return edit(BASE, path[:-1], lambda t: {k: v for k, v in t.items() if k != path[-1]})


def _renders_finite(scene: m.Scene) -> None:
    """One pass of 500 light paths on an 8×8 film (CPU reference) is finite and non-negative."""
    from dataclasses import replace

    from beamviz.render import Renderer, make_backend

    small = replace(scene, film=replace(scene.film, width=8, height=8),
                    render=replace(scene.render, beams_per_pass=500, passes=1))
    prepared = prepare(small)
    renderer = Renderer(prepared, make_backend(prepared, "cpu"))
    renderer.run(1)
    assert np.isfinite(renderer.image).all() and (renderer.image >= 0).all()


@pytest.mark.parametrize("path", [p for p in KEY_PATHS if p in DOCUMENTED_DEFAULTS],
                         ids=loader_key)
def test_missing_optional_key_takes_the_documented_default(path: tuple) -> None:
    loaded = outcome(lambda: scene_from_dict(_without(path)))
    assert isinstance(loaded, m.Scene), loaded
    assert loaded == scene_from_dict(edit(BASE, path, lambda _: DOCUMENTED_DEFAULTS[path]))
    _renders_finite(loaded)


@pytest.mark.parametrize("path", [p for p in KEY_PATHS if p not in DOCUMENTED_DEFAULTS],
                         ids=loader_key)
def test_missing_required_key_is_a_scene_error_naming_it(path: tuple) -> None:
    err = outcome(lambda: scene_from_dict(_without(path), source="scene.toml"))
    assert isinstance(err, SceneError), "loaded without a required key"
    assert err.key == loader_key(path)
    assert err.problem == MISSING_PROBLEM.get(path, "is required")
    assert str(err) == f"scene.toml: {loader_key(path)}: {err.problem}"


@pytest.mark.parametrize(("path", "key"), [
    (("light", 0, "position"), "light[0].position"),
    (("light", 0, "power"), "light[0].power"),
    (("medium", 0, "name"), "medium[0].name"),
    (("shape", 1, "radius"), "shape[1].radius"),
    (("shape", 0, "type"), "shape[0].type"),
])
def test_missing_required_key_is_named(path: tuple, key: str) -> None:
    data = edit(BASE, path[:-1], lambda t: {k: v for k, v in t.items() if k != path[-1]})
    err = outcome(lambda: scene_from_dict(data))
    assert isinstance(err, SceneError)
    assert (err.key, err.problem) == (key, "is required")


@pytest.mark.parametrize("path", [("camera", "fov"), ("render", "radius"), ("medium", 0, "g"),
                                  ("light", 0, "power", 1), ("camera", "position")])
def test_integer_beyond_float_range_is_a_scene_error(path: tuple) -> None:
    data = edit(BASE, path, lambda _: HUGE_INT)
    err = outcome(lambda: scene_from_dict(data, source="scene.toml"))
    assert isinstance(err, SceneError), "an integer beyond float range was accepted"
    # A vector names its first element.
    key = loader_key(path) + ("[0]" if path == ("camera", "position") else "")
    assert err.key == key
    assert err.problem == "must be finite, got an integer of 1329 bits"
    assert str(err).startswith(f"scene.toml: {key}: ")


def test_integer_literal_of_5000_digits_is_a_scene_error(folder: Path) -> None:
    # Python's int() refuses literals over 4300 digits inside the TOML parser, which then
    # gives no line, so the error names the file (an empty key path) and the parser's reason.
    assert "seed = 1\n" in BASE_TEXT
    err = load_text(folder, BASE_TEXT.replace("seed = 1\n", "seed = 1" + "0" * 5000 + "\n"))
    assert isinstance(err, SceneError), "a 5000-digit integer literal was accepted"
    assert err.key == ""
    assert err.problem.startswith("invalid TOML: ") and "4300 digits" in err.problem
    assert str(err) == f"{folder / 'scene.toml'}: {err.problem}"


def test_huge_integers_where_integers_belong() -> None:
    def load(path: tuple, value: int) -> m.Scene | SceneError:
        return outcome(lambda: scene_from_dict(edit(BASE, path, lambda _: value)))

    assert load(("film", "width"), HUGE_INT).key == "film.width"
    assert load(("render", "seed"), -HUGE_INT).key == "render.seed"
    # Counts beyond any machine's reach are refused, not accepted as unbounded loops.
    assert load(("render", "passes"), HUGE_INT).key == "render.passes"
    assert load(("render", "max_bounces"), HUGE_INT).key == "render.max_bounces"


def test_a_hundred_thousand_lights_are_refused_in_bounded_time() -> None:
    data = edit(BASE, ("light",), lambda lights: lights * 10**5)
    with time_limit(3):
        err = outcome(lambda: scene_from_dict(data))
    assert isinstance(err, SceneError) and err.key == "light" and "at most" in err.problem


def test_many_media_boxes_load_in_bounded_time() -> None:
    n = 20_000
    media = [{"name": f"m{i}", "type": "homogeneous", "sigma_a": 0.1, "sigma_s": 0.1,
              "box": {"min": [10.0 + 2 * i, 0.0, 0.0], "max": [11.0 + 2 * i, 1.0, 1.0]}}
             for i in range(n)]
    data = edit(BASE, ("medium",), lambda old: old + media)
    with time_limit(3):
        err = outcome(lambda: scene_from_dict(data))
    assert isinstance(err, SceneError) and err.key == "medium" and "at most" in err.problem


# ---------------------------------------------------------------------------------------------
# Deep nesting (raw TOML text and in-process)


def _nested_text(kind: str, depth: int, where: str) -> str:
    """The base scene with something nested `depth` deep: a value (array, inline table, or
    both alternating) at the top level, as camera.position or as light[0].power; or a table
    header ``[x.a.a...]`` / ``[[x.a.a...]]`` below film, render or the last light."""
    if kind in ("header", "array-header"):
        section = {"top": "film", "camera": "render", "light": "light"}[where]
        dotted = ".".join([section] + ["a"] * depth)
        header = f"[{dotted}]" if kind == "header" else f"[[{dotted}]]"
        return BASE_TEXT + f"\n{header}\nx = 1\n"
    value = {
        "array": "[" * depth + "]" * depth,
        "inline": "{ a = " * depth + "1" + " }" * depth,
        "mixed": "[{ a = " * depth + "1" + " }]" * depth,
    }[kind]
    if where == "top":
        return BASE_TEXT.replace("[film]", f"deep = {value}\n[film]")
    line = {"camera": "position = [0.0, 1.0, 4.0]", "light": "power = [60.0, 57.0, 50.0]"}[where]
    assert line in BASE_TEXT
    return BASE_TEXT.replace(line, f"{line.split(' =')[0]} = {value}")


@FEW
@given(st.sampled_from(["array", "inline", "mixed", "header", "array-header"]),
       st.sampled_from([1, 10, 100, 1000, 10**4]), st.sampled_from(["top", "camera", "light"]))
def test_deep_nesting_in_toml(folder: Path, kind: str, depth: int, where: str) -> None:
    err = load_text(folder, _nested_text(kind, depth, where))
    assert isinstance(err, SceneError)


@pytest.mark.parametrize("path", [("film",), ("camera", "position"), ("light",),
                                  ("shape", 0, "material"), ("medium", 0, "box", "min")])
def test_deep_nesting_in_a_dict(path: tuple) -> None:
    deep: Any = 1.0
    for i in range(10**4):
        deep = [deep] if i % 2 else {"a": deep}
    err = outcome(lambda: scene_from_dict(edit(BASE, path, lambda _: deep)))
    assert isinstance(err, SceneError)


# ---------------------------------------------------------------------------------------------
# Bytes that are not UTF-8, not TOML or not text


@FAST
@given(st.binary(max_size=3000))
@example(b"")
@example(b"\x89PNG\r\n\x1a\n" + bytes(64))
@example(b"\x7fELF\x02\x01\x01" + bytes(64))
@example(b"\x1f\x8b\x08\x00" + bytes(32))
@example(b"\xef\xbb\xbf" + BASE_TEXT.encode())
@example(BASE_TEXT.encode("utf-16"))
@example(BASE_TEXT.encode().replace(b"\n", b"\x00"))
@example(b"\n \t# only a comment\n")
def test_arbitrary_bytes(folder: Path, raw: bytes) -> None:
    err = load_text(folder, raw)
    assert isinstance(err, SceneError)  # nothing here has a light


@FAST
@given(st.integers(0, len(BASE_TEXT)), st.integers(0x80, 0xFF), st.booleans())
def test_one_invalid_byte_in_valid_toml(folder: Path, at: int, byte: int, insert: bool) -> None:
    raw = BASE_TEXT.encode()  # ASCII, so any byte ≥ 0x80 alone is invalid UTF-8 where it is
    raw = raw[:at] + bytes([byte]) + raw[at + (0 if insert else 1):]
    err = load_text(folder, raw)
    assert isinstance(err, SceneError)
    assert err.key == "" and err.problem == f"not UTF-8 text (byte {at})"


def test_empty_file_has_no_light(folder: Path) -> None:
    err = load_text(folder, b"")
    assert isinstance(err, SceneError) and err.key == "light"


def test_scene_path_that_is_not_a_file(folder: Path) -> None:
    for path in (folder, folder / "absent.toml"):
        assert isinstance(outcome(lambda p=path: load_scene(p)), SceneError)


# ---------------------------------------------------------------------------------------------
# Mesh paths: only files beside or below the scene file

TETRA_OBJ = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n"
PARTS = ["..", ".", "", "sub", "inside.obj", "outside.obj", "link_out.obj", "link_abs.obj",
         "link_dir.obj", "dangling.obj", "up.obj", "missing.obj", "x.ply", "inside.OBJ"]


@pytest.fixture(scope="module")
def mesh_site(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """root/outside.obj, root/scene/{inside.obj, sub/inside.obj, sub/up.obj -> ../inside.obj,
    link_out.obj -> ../outside.obj, link_abs.obj -> /abs/outside.obj, link_dir.obj -> sub,
    dangling.obj -> nowhere}; returns root/scene."""
    root = tmp_path_factory.mktemp("meshes")
    scene = root / "scene"
    (scene / "sub").mkdir(parents=True)
    for path in (root / "outside.obj", scene / "inside.obj", scene / "sub" / "inside.obj"):
        path.write_text(TETRA_OBJ, encoding="utf-8")
    (scene / "sub" / "up.obj").symlink_to("../inside.obj")
    (scene / "link_out.obj").symlink_to("../outside.obj")
    (scene / "link_abs.obj").symlink_to(root / "outside.obj")
    (scene / "link_dir.obj").symlink_to("sub")
    (scene / "dangling.obj").symlink_to("nowhere.obj")
    return scene


def with_mesh(file: str) -> dict[str, Any]:
    return edit(BASE, ("shape",), lambda shapes: [*shapes, {"type": "mesh", "file": file}])


def allowed(site: Path, file: str) -> bool:
    target = Path(os.path.realpath(site / file))
    return (file.lower().endswith((".obj", ".ply")) and target.is_file()
            and target.is_relative_to(site.resolve()))


mesh_names = st.one_of(
    st.lists(st.sampled_from(PARTS), min_size=1, max_size=5).map("/".join),
    st.text(st.characters(blacklist_characters="\x00"), max_size=40).map(lambda s: s + ".obj"),
)


@FAST
@given(mesh_names, st.booleans())
@example("../outside.obj", False)
@example("sub/../../outside.obj", False)
@example("link_out.obj", False)
@example("link_abs.obj", False)
@example("link_dir.obj", False)
@example("dangling.obj", False)
@example("missing.obj", False)
@example("sub/up.obj", False)
@example("sub/../inside.obj", False)
@example("outside.obj", True)
def test_mesh_file_outside_the_scene_folder_is_refused(mesh_site: Path, name: str,
                                                       absolute: bool) -> None:
    file = str(mesh_site.parent / name) if absolute else name
    result = outcome(lambda: scene_from_dict(with_mesh(file), base_dir=mesh_site))
    if allowed(mesh_site, file):
        assert isinstance(result, m.Scene), result
        assert result.shapes[-1].geometry.file == file
    else:
        assert isinstance(result, SceneError)
        assert result.key == "shape[2].file"


def test_mesh_refusals_say_why(mesh_site: Path) -> None:
    def problem(file: str) -> str:
        err = outcome(lambda: scene_from_dict(with_mesh(file), base_dir=mesh_site))
        assert isinstance(err, SceneError)
        return err.problem

    assert "lies outside the scene's folder" in problem("../outside.obj")
    assert "lies outside the scene's folder" in problem(str(mesh_site.parent / "outside.obj"))
    assert "lies outside the scene's folder" in problem("link_out.obj")
    assert "mesh file not found" in problem("missing.obj")
    assert "mesh file not found" in problem("link_dir.obj")


@pytest.mark.parametrize("file", ["a\x00.obj", "loop.obj", "n" * 300 + ".obj"],
                         ids=["nul", "symlink-loop", "name-too-long"])
def test_unusable_mesh_names_are_scene_errors(tmp_path: Path, file: str) -> None:
    (tmp_path / "loop.obj").symlink_to("loop.obj")
    outcome(lambda: scene_from_dict(with_mesh(file), base_dir=tmp_path))


# ---------------------------------------------------------------------------------------------
# Mesh files are data, never code


class _Payload:
    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


def _payloads(marker: Path) -> dict[str, bytes]:
    py = (f"import os\nos.system('touch {marker}')\n"
          f"__import__('pathlib').Path({str(marker)!r}).touch()\n").encode()
    pickles = [pickle.dumps(_Payload(marker), protocol=p) for p in (0, 2, 5)]
    return {
        "python.obj": py,
        "python-with-geometry.obj": TETRA_OBJ.encode() + b"#!/usr/bin/env python\n" + py,
        "pickle0.obj": pickles[0],
        "pickle5.obj": pickles[2],
        "geometry-then-pickle.obj": TETRA_OBJ.encode() + pickles[0],
        "mtllib.obj": b"mtllib evil.py\nusemtl x\n" + TETRA_OBJ.encode(),
        "evil.py": py,
        "pickle.ply": b"ply\nformat binary_little_endian 1.0\nelement vertex 1\n"
                      b"property float x\nend_header\n" + pickles[1],
        "python.ply": b"ply\nformat ascii 1.0\ncomment " + py.replace(b"\n", b" ") + b"\n"
                      b"element vertex 3\nproperty float x\nproperty float y\n"
                      b"property float z\nelement face 1\nproperty list uchar int "
                      b"vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n",
        "pickle-only.ply": pickles[1],
    }


def test_mesh_payloads_are_never_executed(tmp_path: Path) -> None:
    marker = tmp_path / "EXECUTED"
    payloads = _payloads(marker)
    for name, content in payloads.items():
        (tmp_path / name).write_bytes(content)
    kinds = set()
    for name in (n for n in payloads if n.endswith((".obj", ".ply"))):
        scene_path = tmp_path / f"{name}.toml"
        scene_path.write_text(BASE_TEXT + f'\n[[shape]]\ntype = "mesh"\nfile = "{name}"\n',
                              encoding="utf-8")
        result = outcome(lambda p=scene_path: prepare(load_scene(p)))
        assert not marker.exists(), f"{name} was executed"
        kinds.add(type(result).__name__)
    assert kinds == {"PreparedScene", "SceneError"}  # some read as geometry, some refused
    proc = run_cli("info", tmp_path / "geometry-then-pickle.obj.toml", cwd=tmp_path)
    assert proc.returncode == 0 and "Traceback" not in proc.stderr, proc.stderr
    proc = run_cli("info", tmp_path / "pickle0.obj.toml", cwd=tmp_path)
    assert_clean_error(proc, "has no triangles")
    assert not marker.exists()


# ---------------------------------------------------------------------------------------------
# The command line: exit 2, one line, no traceback


@st.composite
def broken_files(draw) -> bytes:
    kind = draw(st.sampled_from(["mutated", "bytes", "invalid-byte", "deep"]))
    if kind == "mutated":
        data = draw(mutated())
        assume(isinstance(outcome(lambda: scene_from_dict(data)), SceneError))
        return to_toml(data).encode()
    if kind == "bytes":
        return draw(st.binary(min_size=1, max_size=200))
    if kind == "invalid-byte":
        at = draw(st.integers(0, len(BASE_TEXT)))
        return BASE_TEXT.encode()[:at] + b"\xff" + BASE_TEXT.encode()[at:]
    return _nested_text("array", 10**4, "camera").encode()


@CLI
@given(broken_files())
def test_cli_exits_2_with_one_line(folder: Path, raw: bytes) -> None:
    scene = folder / "cli.toml"
    scene.write_bytes(raw)
    expected = outcome(lambda: load_scene(scene))
    assert isinstance(expected, SceneError)
    proc = run_cli("render", scene, "-o", folder / "cli.exr", *TINY, cwd=folder)
    line = assert_clean_error(proc, str(scene))
    assert line == f"beamviz: error: {expected}"
    assert not (folder / "cli.exr").exists()
