"""Strict scene loading: TOML file or plain dict -> `beamviz.scene.model.Scene`.

Every key is checked: unknown keys, wrong types, out-of-range values and combinations that
make no sense raise `SceneError` naming the file, the key path (``medium[0].sigma_s``) and what
to change. Nothing is derived here; see `prepare`.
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

MESH_SUFFIXES = (".obj", ".ply")
MAX_FILM_SIZE = 16384  # pixels per side
MAX_BEAMS_PER_PASS = 10**9  # light paths per pass (memory is checked again before a render)
MAX_CAMERA_DEPTH = 64  # specular events per camera path; each one is a full ray-cast pass


class _Table:
    """One TOML table being read; remembers which keys were used so leftovers are errors."""

    def __init__(self, data: Any, key: str, source: str) -> None:
        if not isinstance(data, Mapping):
            raise SceneError(source, key, f"must be a table, got {_kind(data)}")
        self.data = data
        self.key = key
        self.source = source
        self.used: set[str] = set()

    def path(self, name: str) -> str:
        return f"{self.key}.{name}" if self.key else name

    def error(self, name: str, problem: str) -> SceneError:
        return SceneError(self.source, self.path(name), problem)

    def has(self, name: str) -> bool:
        return name in self.data

    def raw(self, name: str, default: Any = ...) -> Any:
        self.used.add(name)
        if name not in self.data:
            if default is ...:
                unread = [k for k in self.data if isinstance(k, str) and k not in self.used]
                near = difflib.get_close_matches(name, unread, n=1)
                if near:
                    raise self.error(near[0], f"unknown key (did you mean {name!r}?)")
                raise self.error(name, "is required")
            return default
        return self.data[name]

    def number(
        self,
        name: str,
        default: Any = ...,
        *,
        low: float | None = None,
        high: float | None = None,
        low_open: bool = False,
        high_open: bool = False,
    ) -> float:
        value = self.raw(name, default)
        return _check_number(value, self.error, name, low, high, low_open, high_open)

    def integer(self, name: str, default: Any = ..., *, low: int | None = None,
                high: int = 2**63 - 1) -> int:
        value = self.raw(name, default)
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(name, f"must be an integer, got {_kind(value)}")
        if low is not None and value < low:
            raise self.error(name, f"must be ≥ {low}, got {_short(value)}")
        if value > high:
            raise self.error(name, f"must be ≤ {high}, got {_short(value)}")
        return value

    def boolean(self, name: str, default: Any = ...) -> bool:
        value = self.raw(name, default)
        if not isinstance(value, bool):
            raise self.error(name, f"must be true or false, got {_kind(value)}")
        return value

    def string(self, name: str, default: Any = ..., *, choices: tuple[str, ...] = ()) -> str:
        value = self.raw(name, default)
        if not isinstance(value, str):
            raise self.error(name, f"must be a string, got {_kind(value)}")
        if choices and value not in choices:
            raise self.error(name, f"must be one of {', '.join(choices)}; got {value!r}")
        return value

    def vector(
        self, name: str, default: Any = ..., *, size: int = 3, low: float | None = None,
        high: float | None = None,
    ) -> tuple[float, ...]:
        value = self.raw(name, default)
        if isinstance(value, int | float) and not isinstance(value, bool) and size == 3:
            value = [value] * 3  # a grey colour or a uniform scale may be written as one number
        if not isinstance(value, list | tuple) or len(value) != size:
            raise self.error(name, f"must be a list of {size} numbers, got {_kind(value)}")
        return tuple(
            _check_number(v, self.error, f"{name}[{i}]", low, high, False, False)
            for i, v in enumerate(value)
        )

    def table(self, name: str, default: Any = ...) -> _Table | None:
        value = self.raw(name, default)
        if value is None:
            return None
        return _Table(value, self.path(name), self.source)

    def finish(self) -> None:
        unknown = sorted(set(self.data) - self.used)
        if unknown:
            known = ", ".join(sorted(self.used))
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
    film = m.Film(width=t.integer("width", 256, low=1), height=t.integer("height", 256, low=1))
    for name, value in (("width", film.width), ("height", film.height)):
        if value > MAX_FILM_SIZE:
            raise t.error(name, f"must be ≤ {MAX_FILM_SIZE} pixels, got {value}")
    return film


def _camera(t: _Table) -> m.Camera:
    position = t.vector("position", (0.0, 1.0, 4.0))
    look_at = t.vector("look_at", (0.0, 1.0, 0.0))
    up = _nonzero(t, "up", t.vector("up", (0.0, 1.0, 0.0)))
    fov = t.number("fov", 40.0, low=0.0, high=180.0, low_open=True, high_open=True)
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
    lens_radius = t.number("lens_radius", 0.0, low=0.0)
    focus = (t.number("focus_distance", low=0.0, low_open=True) if t.has("focus_distance")
             else None)
    return m.Camera(position=position, look_at=look_at, up=up, fov=fov,
                    lens_radius=lens_radius, focus_distance=focus)


def _render(t: _Table) -> m.RenderSettings:
    d = m.RenderSettings()
    return m.RenderSettings(
        passes=t.integer("passes", d.passes, low=1),
        beams_per_pass=t.integer("beams_per_pass", d.beams_per_pass, low=1,
                                 high=MAX_BEAMS_PER_PASS),
        radius=t.number("radius", d.radius, low=0.0, low_open=True),
        alpha=t.number("alpha", d.alpha, low=0.0, high=1.0, low_open=True),
        max_bounces=t.integer("max_bounces", d.max_bounces, low=0),
        camera_depth=t.integer("camera_depth", d.camera_depth, low=0, high=MAX_CAMERA_DEPTH),
        seed=t.integer("seed", d.seed, low=0),
        kernel=t.string("kernel", d.kernel, choices=m.KERNELS),
        jitter=t.boolean("jitter", d.jitter),
        dsm_resolution=t.integer("dsm_resolution", d.dsm_resolution, low=1),
        dsm_slices=t.integer("dsm_slices", d.dsm_slices, low=1),
        surface_radius=(t.number("surface_radius", low=0.0, low_open=True)
                        if t.has("surface_radius") else None),
        surface_alpha=t.number("surface_alpha", d.surface_alpha, low=0.0, high=1.0,
                               low_open=True),
    )


def _point_light(t: _Table) -> m.PointLight:
    return m.PointLight(position=t.vector("position"), power=t.vector("power", low=0.0))


def _spot_light(t: _Table) -> m.SpotLight:
    return m.SpotLight(
        position=t.vector("position"),
        direction=_nonzero(t, "direction", t.vector("direction")),
        cone_angle=t.number("cone_angle", low=0.0, high=90.0, low_open=True),
        power=t.vector("power", low=0.0),
    )


def _directional_light(t: _Table) -> m.DirectionalLight:
    aperture = t.table("aperture")
    assert aperture is not None
    light = m.DirectionalLight(
        direction=_nonzero(t, "direction", t.vector("direction")),
        irradiance=t.vector("irradiance", low=0.0),
        aperture_center=aperture.vector("center"),
        aperture_radius=aperture.number("radius", low=0.0, low_open=True),
    )
    aperture.finish()
    return light


LIGHT_TYPES: dict[str, Callable[[_Table], m.Light]] = {
    "point": _point_light,
    "spot": _spot_light,
    "directional": _directional_light,
}


def _box(t: _Table, name: str) -> m.AABB | None:
    box = t.table(name, None)
    if box is None:
        return None
    lo, hi = box.vector("min"), box.vector("max")
    box.finish()
    if any(a >= b for a, b in zip(lo, hi, strict=True)):
        raise box.error("max", "must be greater than min on every axis")
    return m.AABB(min=lo, max=hi)


def _homogeneous(t: _Table) -> m.HomogeneousMedium:
    return m.HomogeneousMedium(
        name=t.string("name"),
        sigma_a=t.vector("sigma_a", low=0.0),
        sigma_s=t.vector("sigma_s", low=0.0),
        g=t.number("g", 0.0, low=-1.0, high=1.0, low_open=True, high_open=True),
        box=_box(t, "box"),
    )


MAX_GRID_VOXELS = 256**3


def _noise(t: _Table) -> m.NoiseDensity:
    d = m.NoiseDensity()
    resolution = tuple(int(v) for v in t.vector("resolution", d.resolution, low=2))
    if any(r != v for r, v in zip(resolution, t.vector("resolution", d.resolution),
                                   strict=True)):
        raise t.error("resolution", "must be whole numbers")
    if np.prod(resolution) > MAX_GRID_VOXELS:
        raise t.error("resolution", f"at most {MAX_GRID_VOXELS} voxels")
    return m.NoiseDensity(
        seed=t.integer("seed", d.seed, low=0),
        resolution=resolution,
        frequency=t.number("frequency", d.frequency, low=0.0, low_open=True, high=1024.0),
        octaves=t.integer("octaves", d.octaves, low=1),
        threshold=t.number("threshold", d.threshold, low=0.0, high=1.0, high_open=True),
    )


def _grid(t: _Table, base_dir: Path) -> m.GridMedium:
    sigma_a = t.vector("sigma_a", low=0.0)
    sigma_s = t.vector("sigma_s", low=0.0)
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
    file = None
    noise = None
    if has_file:
        file = t.string("file")
        if not file.lower().endswith(".npy"):
            raise t.error("file", f"must be a .npy file, got {file!r}")
        path = _data_path(t, "file", base_dir, file, "density")
        load_density(path, t.source, t.path("file"))  # checked now, loaded again in prepare
    else:
        table = t.table("noise")
        assert table is not None
        noise = _noise(table)
        table.finish()
    return m.GridMedium(name=t.string("name"), sigma_a=sigma_a, sigma_s=sigma_s, box=box,
                        g=t.number("g", 0.0, low=-1.0, high=1.0, low_open=True,
                                   high_open=True),
                        file=file, noise=noise)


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
    return m.Diffuse(albedo=t.vector("albedo", (0.8, 0.8, 0.8), low=0.0, high=1.0))


def _dielectric(t: _Table) -> m.Dielectric:
    return m.Dielectric(ior=t.number("ior", 1.5, low=0.0, low_open=True))


MATERIAL_TYPES: dict[str, Callable[[_Table], m.Material]] = {
    "diffuse": _diffuse,
    "mirror": lambda t: m.Mirror(),
    "dielectric": _dielectric,
    "null": lambda t: m.NullMaterial(),
}


def _quad(t: _Table, base_dir: Path) -> m.Quad:
    normal = _nonzero(t, "normal", t.vector("normal", (0.0, 1.0, 0.0)))
    tangent = t.vector("tangent", None) if t.has("tangent") else None
    if tangent is not None:
        _nonzero(t, "tangent", tangent)
        cross = (
            normal[1] * tangent[2] - normal[2] * tangent[1],
            normal[2] * tangent[0] - normal[0] * tangent[2],
            normal[0] * tangent[1] - normal[1] * tangent[0],
        )
        if math.hypot(*cross) < 1e-6 * math.hypot(*normal) * math.hypot(*tangent):
            raise t.error("tangent", "must not be parallel to normal")
    size = t.vector("size", size=2, low=0.0)
    if min(size) <= 0.0:
        raise t.error("size", "both sides must be > 0")
    return m.Quad(center=t.vector("center"), normal=normal, size=size, tangent=tangent)


def _sphere(t: _Table, base_dir: Path) -> m.Sphere:
    return m.Sphere(center=t.vector("center"), radius=t.number("radius", low=0.0, low_open=True))


def _box_shape(t: _Table, base_dir: Path) -> m.BoxShape:
    lo, hi = t.vector("min"), t.vector("max")
    if any(a >= b for a, b in zip(lo, hi, strict=True)):
        raise t.error("max", "must be greater than min on every axis")
    return m.BoxShape(min=lo, max=hi)


def _data_path(t: _Table, key: str, base_dir: Path, file: str, what: str) -> Path:
    """A data file named by the scene: inside the scene's folder (links resolved), existing."""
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
    file = t.string("file")
    if not file.lower().endswith(MESH_SUFFIXES):
        raise t.error("file", f"must be an OBJ or PLY file, got {file!r}")
    _data_path(t, "file", base_dir, file, "mesh")  # inside the scene folder, and present
    scale = t.vector("scale", (1.0, 1.0, 1.0))
    if any(abs(s) < 1e-12 for s in scale):
        raise t.error("scale", "must be non-zero on every axis")
    return m.MeshShape(
        file=file,
        translate=t.vector("translate", (0.0, 0.0, 0.0)),
        scale=scale,
        rotate=t.vector("rotate", (0.0, 0.0, 0.0)),
    )


GEOMETRY_TYPES: dict[str, Callable[[_Table, Path], m.Geometry]] = {
    "quad": _quad,
    "sphere": _sphere,
    "box": _box_shape,
    "mesh": _mesh,
}


def _typed(t: _Table, registry: Mapping[str, Callable], *args):
    kind = t.string("type", choices=tuple(registry))
    return registry[kind](t, *args)


def _shape(t: _Table, base_dir: Path) -> m.Shape:
    geometry = _typed(t, GEOMETRY_TYPES, base_dir)
    material_table = t.table("material", None)
    material: m.Material = m.Diffuse()
    if material_table is not None:
        material = _typed(material_table, MATERIAL_TYPES)
        material_table.finish()
    interior = t.string("interior") if t.has("interior") else None
    if interior is not None and isinstance(geometry, m.Quad):
        raise t.error("interior", "a quad is not closed; only sphere, box and mesh hold media")
    return m.Shape(geometry=geometry, material=material, interior=interior)


MAX_ITEMS = {"light": 64, "medium": 64, "shape": 4096}


def _list(top: _Table, name: str) -> list[_Table]:
    value = top.raw(name, [])
    if isinstance(value, Mapping):
        value = [value]  # a single [light] table instead of [[light]]
    if not isinstance(value, list):
        raise top.error(name, f"must be an array of tables ([[{name}]]), got {_kind(value)}")
    if len(value) > MAX_ITEMS[name]:
        raise top.error(name, f"at most {MAX_ITEMS[name]} [[{name}]] tables, got {len(value)}")
    return [_Table(v, f"{name}[{i}]", top.source) for i, v in enumerate(value)]


# ---------------------------------------------------------------------------------------------
# Entry points


def scene_from_dict(data: Mapping[str, Any], *, source: str = "<dict>",
                    base_dir: str | os.PathLike = ".") -> m.Scene:
    """Build a `Scene` from a plain dict laid out like the TOML file (strictly checked)."""
    top = _Table(data, "", source)
    base = Path(base_dir)
    sections_read = []
    for name, build_section in (("film", _film), ("camera", _camera), ("render", _render)):
        table = top.table(name, {})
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
