"""Strict scene loading: TOML file or plain dict -> `beamviz.scene.model.Scene`.

Every key is checked: unknown keys, wrong types, out-of-range values and combinations that
make no sense raise `SceneError` naming the file, the key path (``medium[0].sigma_s``) and what
to change. Each key's kind, default and range come from its declaration in `schema` (which
also gives the JSON Schema); the checks across keys live here. Nothing is derived here; see
`prepare`.
"""

from __future__ import annotations

import difflib
import math
import os
import tomllib
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from beamviz.errors import SceneError
from beamviz.scene import model as m
from beamviz.scene import schema
from beamviz.scene.schema import MAX_BEAMS_PER_PASS as MAX_BEAMS_PER_PASS
from beamviz.scene.schema import MAX_FILM_SIZE as MAX_FILM_SIZE

MESH_SUFFIXES = (".obj", ".ply")


class _Table:
    """One TOML table being read against its layout in `schema`; remembers which keys were
    used so leftovers are errors."""

    def __init__(self, data: Any, key: str, source: str,
                 spec: schema.Table | schema.Variants) -> None:
        if not isinstance(data, Mapping):
            raise SceneError(source, key, f"must be a table, got {_kind(data)}")
        self.data = data
        self.key = key
        self.source = source
        self.spec = spec
        self.keys = spec.by_name()
        self.used: set[str] = set()

    def path(self, name: str) -> str:
        return f"{self.key}.{name}" if self.key else name

    def error(self, name: str, problem: str) -> SceneError:
        return SceneError(self.source, self.path(name), problem)

    def has(self, name: str) -> bool:
        return name in self.data

    def typed(self) -> str:
        """Read `type` and take on the keys of that variant."""
        assert isinstance(self.spec, schema.Variants)
        kind = self.get("type")
        self.keys = self.spec.by_name(kind)
        return kind

    def raw(self, name: str) -> Any:
        self.used.add(name)
        if name not in self.data:
            default = self.keys[name].default
            if default is schema.REQUIRED:
                unknown = [k for k in self.data if isinstance(k, str) and k not in self.keys]
                near = difflib.get_close_matches(name, unknown, n=1)
                if near:
                    raise self.error(near[0], f"unknown key (did you mean {name!r}?)")
                raise self.error(name, "is required")
            return default
        return self.data[name]

    def get(self, name: str) -> Any:
        """The checked value of key `name` (its default when absent; None for an optional key
        without one)."""
        key = self.keys[name]
        if key.default is None and name not in self.data:
            self.used.add(name)
            return None
        value = self.raw(name)
        if key.kind in (schema.NUMBER, schema.VEC2, schema.VEC3):
            bounds = (key.low, key.high, key.low_open, key.high_open)
            if key.kind == schema.NUMBER:
                return _check_number(value, self.error, name, *bounds)
            return self._vector(name, value, 2 if key.kind == schema.VEC2 else 3, *bounds)
        if key.kind == schema.INTEGER:
            return self._integer(name, value, key)
        if key.kind == schema.BOOLEAN:
            if not isinstance(value, bool):
                raise self.error(name, f"must be true or false, got {_kind(value)}")
            return value
        if key.kind == schema.STRING:
            if not isinstance(value, str):
                raise self.error(name, f"must be a string, got {_kind(value)}")
            if key.choices and value not in key.choices:
                raise self.error(name, f"must be one of {', '.join(key.choices)}; got {value!r}")
            return value
        assert key.kind == schema.TABLE and key.table is not None, key
        return _Table(value, self.path(name), self.source, key.table)

    def values(self) -> dict[str, Any]:
        """Every key of the table, checked, by name."""
        return {name: self.get(name) for name in self.keys}

    def _integer(self, name: str, value: Any, key: schema.Key) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(name, f"must be an integer, got {_kind(value)}")
        if key.low is not None and value < key.low:
            raise self.error(name, f"must be ≥ {key.low}, got {_short(value)}")
        high = 2**63 - 1 if key.high is None else key.high
        if value > high:
            unit = f" {key.unit}" if key.unit else ""
            raise self.error(name, f"must be ≤ {high}{unit}, got {_short(value)}")
        return value

    def _vector(self, name: str, value: Any, size: int, *bounds) -> tuple[float, ...]:
        if isinstance(value, int | float) and not isinstance(value, bool) and size == 3:
            value = [value] * 3  # a grey colour or a uniform scale may be written as one number
        if not isinstance(value, list | tuple) or len(value) != size:
            raise self.error(name, f"must be a list of {size} numbers, got {_kind(value)}")
        return tuple(_check_number(v, self.error, f"{name}[{i}]", *bounds)
                     for i, v in enumerate(value))

    def finish(self) -> None:
        unknown = sorted(set(self.data) - self.used)
        if unknown:
            known = ", ".join(sorted(self.keys))
            raise self.error(unknown[0], f"unknown key (known keys here: {known})")


def _short(value: int) -> str:
    """An integer as text, or its size where printing it would be absurd (or fail)."""
    return str(value) if value.bit_length() <= 64 else f"an integer of {value.bit_length()} bits"


def _kind(value: Any) -> str:
    if isinstance(value, bool):
        return f"a boolean ({value})"
    if isinstance(value, int) and value.bit_length() > 64:
        return f"an integer of {value.bit_length()} bits"
    if isinstance(value, int | float):
        return f"a number ({value})"
    if isinstance(value, str):
        return f"a string ({value!r})"
    if isinstance(value, list | tuple):
        return f"a list of {len(value)}"
    if isinstance(value, Mapping):
        return "a table"
    return type(value).__name__


def _check_number(value, error, name, low, high, low_open, high_open) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise error(name, f"must be a number, got {_kind(value)}")
    try:
        value = float(value)
    except OverflowError:  # an integer beyond float range (str() of it may fail as well)
        raise error(name, f"must be finite, got an integer of {value.bit_length()} bits") \
            from None
    if not math.isfinite(value):
        raise error(name, f"must be finite, got {value}")
    if low is not None and (value <= low if low_open else value < low):
        raise error(name, f"must be {'>' if low_open else '≥'} {low:g}, got {value:g}")
    if high is not None and (value >= high if high_open else value > high):
        raise error(name, f"must be {'<' if high_open else '≤'} {high:g}, got {value:g}")
    return value


def _nonzero(t: _Table, name: str, vec: tuple[float, ...]) -> tuple[float, ...]:
    if math.hypot(*vec) < 1e-12:
        raise t.error(name, "must be a non-zero vector")
    return vec


# ---------------------------------------------------------------------------------------------
# Sections


def _film(t: _Table) -> m.Film:
    return m.Film(**t.values())


def _camera(t: _Table) -> m.Camera:
    position, look_at = t.get("position"), t.get("look_at")
    up = _nonzero(t, "up", t.get("up"))
    fov = t.get("fov")
    view = [b - a for a, b in zip(position, look_at, strict=True)]
    if math.hypot(*view) < 1e-9:
        raise t.error("look_at", "must differ from camera.position (the view direction is zero)")
    cross = (
        view[1] * up[2] - view[2] * up[1],
        view[2] * up[0] - view[0] * up[2],
        view[0] * up[1] - view[1] * up[0],
    )
    if math.hypot(*cross) < 1e-9 * math.hypot(*view) * math.hypot(*up):
        raise t.error("up", "must not be parallel to the view direction (look_at - position)")
    return m.Camera(position=position, look_at=look_at, up=up, fov=fov,
                    lens_radius=t.get("lens_radius"), focus_distance=t.get("focus_distance"))


def _render(t: _Table) -> m.RenderSettings:
    settings = m.RenderSettings(**t.values())
    low, high = m.adaptive_width_range(settings)
    if low > high:
        raise t.error("beam_width_min" if t.has("beam_width_min") else "beam_width_max",
                      f"the adaptive width range [{low:g}, {high:g}] m is empty "
                      "(beam_width_min must not exceed beam_width_max)")
    return settings


def _point_light(t: _Table) -> m.PointLight:
    return m.PointLight(position=t.get("position"), power=t.get("power"))


def _spot_light(t: _Table) -> m.SpotLight:
    return m.SpotLight(
        position=t.get("position"),
        direction=_nonzero(t, "direction", t.get("direction")),
        cone_angle=t.get("cone_angle"),
        power=t.get("power"),
    )


def _directional_light(t: _Table) -> m.DirectionalLight:
    aperture = t.get("aperture")
    light = m.DirectionalLight(
        direction=_nonzero(t, "direction", t.get("direction")),
        irradiance=t.get("irradiance"),
        aperture_center=aperture.get("center"),
        aperture_radius=aperture.get("radius"),
    )
    aperture.finish()
    return light


LIGHT_TYPES: dict[str, Callable[[_Table], m.Light]] = {
    "point": _point_light,
    "spot": _spot_light,
    "directional": _directional_light,
}


def _box(t: _Table, name: str) -> m.AABB | None:
    box = t.get(name)
    if box is None:
        return None
    lo, hi = box.get("min"), box.get("max")
    box.finish()
    if any(a >= b for a, b in zip(lo, hi, strict=True)):
        raise box.error("max", "must be greater than min on every axis")
    return m.AABB(min=lo, max=hi)


def _homogeneous(t: _Table) -> m.HomogeneousMedium:
    return m.HomogeneousMedium(
        name=t.get("name"),
        sigma_a=t.get("sigma_a"),
        sigma_s=t.get("sigma_s"),
        g=t.get("g"),
        box=_box(t, "box"),
    )


MAX_GRID_VOXELS = 256**3


def _noise(t: _Table) -> m.NoiseDensity:
    values = t.values()
    resolution = tuple(int(v) for v in values["resolution"])
    if resolution != values["resolution"]:
        raise t.error("resolution", "must be whole numbers")
    if np.prod(resolution) > MAX_GRID_VOXELS:
        raise t.error("resolution", f"at most {MAX_GRID_VOXELS} voxels")
    return m.NoiseDensity(**{**values, "resolution": resolution})


def _grid(t: _Table, base_dir: Path) -> m.GridMedium:
    sigma_a, sigma_s = t.get("sigma_a"), t.get("sigma_s")
    sigma_t = [a + s for a, s in zip(sigma_a, sigma_s, strict=True)]
    if max(sigma_t) - min(sigma_t) > 1e-12 * max(sigma_t):
        raise t.error("sigma_s", "a grid medium needs grey extinction: sigma_a + sigma_s must "
                                 f"be equal in all channels (got {sigma_t})")
    box = _box(t, "box")
    if box is None:
        raise t.error("box", "is required for a grid medium (the world box the grid maps to)")
    has_file, has_noise = t.has("file"), t.has("noise")
    if has_file == has_noise:
        raise t.error("file", "give exactly one density source: file = \"x.npy\" or "
                              "noise = { ... }")
    file = t.get("file")
    noise = None
    if file is not None:
        if not file.lower().endswith(".npy"):
            raise t.error("file", f"must be a .npy file, got {file!r}")
        path = _data_path(t, "file", base_dir, file, "density")
        load_density(path, t.source, t.path("file"))  # checked now, loaded again in prepare
    else:
        table = t.get("noise")
        noise = _noise(table)
        table.finish()
    return m.GridMedium(name=t.get("name"), sigma_a=sigma_a, sigma_s=sigma_s, box=box,
                        g=t.get("g"), file=file, noise=noise)


def load_density(path: Path, source: str, key: str) -> np.ndarray:
    """A density grid from .npy without pickle: 3D, float, finite, ≥ 0, bounded in size."""
    if not path.is_file():
        raise SceneError(source, key, f"density file not found: {path}")
    try:  # memory-mapped: the header is checked before any data is read
        mapped = np.load(path, mmap_mode="r", allow_pickle=False)
    except (ValueError, OSError, EOFError) as err:
        raise SceneError(source, key, f"not a .npy array file: {path} ({err})") from None
    shape, dtype = mapped.shape, mapped.dtype
    if len(shape) != 3:
        raise SceneError(source, key, f"density must be a 3D array, got shape {shape}")
    if int(np.prod(shape)) > MAX_GRID_VOXELS or min(shape) < 1:
        raise SceneError(source, key, f"grid {shape} must have 1 to {MAX_GRID_VOXELS} voxels")
    if dtype.kind != "f":
        raise SceneError(source, key, f"density must be float32/float64, got {dtype}")
    grid = np.array(mapped)
    del mapped
    if not np.all(np.isfinite(grid)) or np.any(grid < 0):
        raise SceneError(source, key, "density values must be finite and ≥ 0")
    return np.asarray(grid, np.float32)


MEDIUM_TYPES: dict[str, Callable[..., m.Medium]] = {
    "homogeneous": lambda t, base_dir: _homogeneous(t),
    "grid": _grid,
}


def _diffuse(t: _Table) -> m.Diffuse:
    return m.Diffuse(albedo=t.get("albedo"))


def _dielectric(t: _Table) -> m.Dielectric:
    return m.Dielectric(ior=t.get("ior"))


MATERIAL_TYPES: dict[str, Callable[[_Table], m.Material]] = {
    "diffuse": _diffuse,
    "mirror": lambda t: m.Mirror(),
    "dielectric": _dielectric,
    "null": lambda t: m.NullMaterial(),
}


def _quad(t: _Table, base_dir: Path) -> m.Quad:
    normal = _nonzero(t, "normal", t.get("normal"))
    tangent = t.get("tangent")
    if tangent is not None:
        _nonzero(t, "tangent", tangent)
        cross = (
            normal[1] * tangent[2] - normal[2] * tangent[1],
            normal[2] * tangent[0] - normal[0] * tangent[2],
            normal[0] * tangent[1] - normal[1] * tangent[0],
        )
        if math.hypot(*cross) < 1e-6 * math.hypot(*normal) * math.hypot(*tangent):
            raise t.error("tangent", "must not be parallel to normal")
    size = t.get("size")
    if min(size) <= 0.0:
        raise t.error("size", "both sides must be > 0")
    return m.Quad(center=t.get("center"), normal=normal, size=size, tangent=tangent)


def _sphere(t: _Table, base_dir: Path) -> m.Sphere:
    return m.Sphere(center=t.get("center"), radius=t.get("radius"))


def _box_shape(t: _Table, base_dir: Path) -> m.BoxShape:
    lo, hi = t.get("min"), t.get("max")
    if any(a >= b for a, b in zip(lo, hi, strict=True)):
        raise t.error("max", "must be greater than min on every axis")
    return m.BoxShape(min=lo, max=hi)


def _data_path(t: _Table, key: str, base_dir: Path, file: str, what: str) -> Path:
    """A data file named by the scene: inside the scene's folder (links resolved), existing.

    An absolute path is allowed when it lies inside that folder too."""
    path = base_dir / file
    try:
        inside = path.resolve().is_relative_to(base_dir.resolve())
        exists = path.is_file()
    except (OSError, ValueError, RuntimeError) as err:  # NUL bytes, link loops, long names
        raise t.error(key, f"unusable {what} path {file!r}: {err}") from None
    if not inside:
        raise t.error(key, f"{what} file {file!r} lies outside the scene's folder {base_dir}; "
                           "keep data files beside or below the scene file")
    if not exists:
        raise t.error(key, f"{what} file not found: {path}")
    return path


def _mesh(t: _Table, base_dir: Path) -> m.MeshShape:
    file = t.get("file")
    if not file.lower().endswith(MESH_SUFFIXES):
        raise t.error("file", f"must be an OBJ or PLY file, got {file!r}")
    _data_path(t, "file", base_dir, file, "mesh")  # inside the scene folder, and present
    scale = t.get("scale")
    if any(abs(s) < 1e-12 for s in scale):
        raise t.error("scale", "must be non-zero on every axis")
    return m.MeshShape(file=file, translate=t.get("translate"), scale=scale,
                       rotate=t.get("rotate"))


GEOMETRY_TYPES: dict[str, Callable[[_Table, Path], m.Geometry]] = {
    "quad": _quad,
    "sphere": _sphere,
    "box": _box_shape,
    "mesh": _mesh,
}


def _typed(t: _Table, registry: Mapping[str, Callable], *args):
    return registry[t.typed()](t, *args)


def _shape(t: _Table, base_dir: Path) -> m.Shape:
    geometry = _typed(t, GEOMETRY_TYPES, base_dir)
    material_table = t.get("material")
    material: m.Material = m.Diffuse()
    if material_table is not None:
        material = _typed(material_table, MATERIAL_TYPES)
        material_table.finish()
    interior = t.get("interior")
    if interior is not None and isinstance(geometry, m.Quad):
        raise t.error("interior", "a quad is not closed; only sphere, box and mesh hold media")
    return m.Shape(geometry=geometry, material=material, interior=interior)


def _list(top: _Table, name: str) -> list[_Table]:
    key = top.keys[name]
    value = top.raw(name)
    if isinstance(value, Mapping):
        value = [value]  # a single [light] table instead of [[light]]
    if not isinstance(value, list):
        raise top.error(name, f"must be an array of tables ([[{name}]]), got {_kind(value)}")
    if len(value) > key.high:
        raise top.error(name, f"at most {key.high} [[{name}]] tables, got {len(value)}")
    return [_Table(v, f"{name}[{i}]", top.source, key.table) for i, v in enumerate(value)]


# ---------------------------------------------------------------------------------------------
# Entry points


def render_settings(values: Mapping[str, Any], *, base: m.RenderSettings | None = None,
                    source: str = "<settings>") -> m.RenderSettings:
    """`RenderSettings` from `values` (keys of the [render] table), the keys not given taken
    from `base` (else the defaults), every one checked exactly as a scene file's [render]
    table is: a SceneError naming `source` and the key for an unknown key, a wrong type or a
    value out of range. With `RenderSettings.to_dict` this is the one way to change settings
    (the command line's flags, converge's --vary, the viewer's keys, bench)."""
    merged = {**(base.to_dict() if base is not None else {}), **values}
    # An optional key left unset (None) is written by leaving it out, as in a file.
    table = _Table({k: v for k, v in merged.items() if v is not None}, "render", source,
                   schema.RENDER)
    settings = _render(table)
    table.finish()
    return settings


def scene_from_dict(data: Mapping[str, Any], *, source: str = "<dict>",
                    base_dir: str | os.PathLike = ".") -> m.Scene:
    """Build a `Scene` from a plain dict laid out like the TOML file (strictly checked)."""
    top = _Table(data, "", source, schema.SCENE)
    base = Path(base_dir)
    sections_read = []
    for name, build_section in (("film", _film), ("camera", _camera), ("render", _render)):
        table = top.get(name)
        sections_read.append(build_section(table))
        table.finish()
    film, camera, render = sections_read
    sections: dict[str, list] = {}
    for name, build in (
        ("light", lambda t: _typed(t, LIGHT_TYPES)),
        ("medium", lambda t: _typed(t, MEDIUM_TYPES, base)),
        ("shape", lambda t: _shape(t, base)),
    ):
        items = []
        for t in _list(top, name):
            items.append(build(t))
            t.finish()
        sections[name] = items
    top.finish()
    scene = m.Scene(
        film=film,
        camera=camera,
        render=render,
        lights=tuple(sections["light"]),
        media=tuple(sections["medium"]),
        shapes=tuple(sections["shape"]),
        source=source,
        base_dir=str(base),
    )
    _check_cross_references(scene)
    return scene


def _check_cross_references(scene: m.Scene) -> None:
    src = scene.source
    if not scene.lights:
        raise SceneError(src, "light", "the scene has no light; add a [[light]] table")
    names: dict[str, int] = {}
    for i, medium in enumerate(scene.media):
        if medium.name in names:
            first = names[medium.name]
            raise SceneError(src, f"medium[{i}].name",
                             f"duplicate medium name {medium.name!r} (also medium[{first}])")
        names[medium.name] = i
    bounded_by_shape = set()
    for i, shape in enumerate(scene.shapes):
        if shape.interior is None:
            continue
        if shape.interior not in names:
            known = ", ".join(names) or "none defined"
            raise SceneError(src, f"shape[{i}].interior",
                             f"no medium is named {shape.interior!r} (media: {known})")
        medium = scene.media[names[shape.interior]]
        if isinstance(medium, m.GridMedium):
            raise SceneError(src, f"shape[{i}].interior",
                             f"grid medium {medium.name!r} is bounded by its box; it cannot "
                             "fill a shape")
        if medium.box is not None:
            raise SceneError(src, f"shape[{i}].interior",
                             f"medium {medium.name!r} already has a box; give it either a box "
                             "or a shape interior, not both")
        bounded_by_shape.add(medium.name)
    for i, medium in enumerate(scene.media):
        if medium.box is None and medium.name not in bounded_by_shape:
            raise SceneError(src, f"medium[{i}].box",
                             f"medium {medium.name!r} has no box and no shape names it as "
                             "interior; give it a box or set interior = "
                             f"{medium.name!r} on a closed shape")
    boxes = [(i, md.box) for i, md in enumerate(scene.media) if md.box is not None]
    for a in range(len(boxes)):
        for b in range(a + 1, len(boxes)):
            (i, p), (j, q) = boxes[a], boxes[b]
            if all(p.min[k] < q.max[k] and q.min[k] < p.max[k] for k in range(3)):
                raise SceneError(src, f"medium[{j}].box",
                                 f"overlaps the box of medium[{i}]; media boxes must not overlap")


def load_scene(path: str | os.PathLike) -> m.Scene:
    """Read and check a TOML scene file. Raises `SceneError` on any problem."""
    path = Path(path)
    source = str(path)
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise SceneError(source, "", "file not found") from None
    except OSError as err:
        raise SceneError(source, "", f"cannot read the file ({err.strerror})") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as err:
        raise SceneError(source, "", f"not UTF-8 text (byte {err.start})") from None
    try:
        data = tomllib.loads(text)
    except ValueError as err:  # TOMLDecodeError, and integer literals too long to convert
        raise SceneError(source, "", f"invalid TOML: {' '.join(str(err).split())}") from None
    except RecursionError:
        raise SceneError(source, "", "invalid TOML: nested too deeply") from None
    return scene_from_dict(data, source=source, base_dir=path.parent)
