"""The scene format declared once: every table, its keys, their kinds, defaults and ranges.

`beamviz.scene.load` reads every key through these declarations (so its type and range
checks, its "known keys" hints and its defaults all come from here), and `json_schema()`
turns the same declarations into a JSON Schema that TOML editor plugins use to complete and
check scene files (`beamviz schema`, docs/scene.schema.json). Checks that involve several
keys (a camera's up against its view direction, unique medium names, ...) stay in the loader.

Adding a key is one `Key(...)` line in its table (plus the model field it fills).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Any

from beamviz.scene import model as m

MAX_FILM_SIZE = 16384  # pixels per side
MAX_BEAMS_PER_PASS = 10**9  # light paths per pass (memory is checked again before a render)
MAX_CAMERA_DEPTH = 64  # specular events per camera path; each one is a full ray-cast pass

NUMBER, INTEGER, BOOLEAN, STRING = "number", "integer", "boolean", "string"
VEC2, VEC3 = "vec2", "vec3"  # lists of numbers; a vec3 may be written as one number
TABLE, TABLES = "table", "tables"  # a nested table; an array of tables ([[light]])


class _Required:
    def __repr__(self) -> str:
        return "REQUIRED"


REQUIRED: Any = _Required()  # a key without a default; None as a default: optional, no value


@dataclass(frozen=True)
class Key:
    """One key of a table.

    kind : NUMBER, INTEGER, BOOLEAN, STRING, VEC2, VEC3, TABLE or TABLES.
    default : the value when the key is absent; REQUIRED, or None for "absent means unset".
    low, high : inclusive bounds (exclusive with low_open / high_open); on a vector each
        component; on TABLES the fewest and most entries.
    choices : the strings a STRING may take.
    table : the layout of a TABLE or of each entry of TABLES.
    unit : appended to a bound in error messages ("pixels").
    """

    name: str
    kind: str
    doc: str
    default: Any = REQUIRED
    low: float | None = None
    high: float | None = None
    low_open: bool = False
    high_open: bool = False
    choices: tuple[str, ...] = ()
    table: Table | Variants | None = None
    unit: str = ""


@dataclass(frozen=True)
class Table:
    """A table with a fixed set of keys."""

    keys: tuple[Key, ...]
    doc: str = ""

    def by_name(self) -> dict[str, Key]:
        return {k.name: k for k in self.keys}


@dataclass(frozen=True)
class Variants:
    """A table whose `type` key picks the rest of its keys: `common` ones plus the variant's."""

    common: tuple[Key, ...]
    types: dict[str, Table]
    doc: str = ""

    def type_key(self) -> Key:
        return Key("type", STRING, "what kind of " + self.doc, choices=tuple(self.types))

    def by_name(self, kind: str | None = None) -> dict[str, Key]:
        keys = {"type": self.type_key(), **{k.name: k for k in self.common}}
        if kind is not None:
            keys.update(self.types[kind].by_name())
        return keys


# ---------------------------------------------------------------------------------------------
# The format (docs/scene-format.md describes each key at length)

_FILM, _CAMERA, _RENDER, _NOISE = m.Film(), m.Camera(), m.RenderSettings(), m.NoiseDensity()
_UNIT = dict(low=0.0, high=1.0, low_open=True)  # (0, 1]
_G = dict(low=-1.0, high=1.0, low_open=True, high_open=True)  # (-1, 1)
_POSITIVE = dict(low=0.0, low_open=True)

FILM = Table((
    Key("width", INTEGER, "image width, pixels", _FILM.width, low=1, high=MAX_FILM_SIZE,
        unit="pixels"),
    Key("height", INTEGER, "image height, pixels", _FILM.height, low=1, high=MAX_FILM_SIZE,
        unit="pixels"),
), "image size")

CAMERA = Table((
    Key("position", VEC3, "eye position, m", _CAMERA.position),
    Key("look_at", VEC3, "point the camera looks at, m", _CAMERA.look_at),
    Key("up", VEC3, "up hint (non-zero, not parallel to the view direction)", _CAMERA.up),
    Key("fov", NUMBER, "vertical field of view, degrees", _CAMERA.fov, low=0.0, high=180.0,
        low_open=True, high_open=True),
    Key("lens_radius", NUMBER, "thin-lens aperture radius, m (0: pinhole)",
        _CAMERA.lens_radius, low=0.0),
    Key("focus_distance", NUMBER, "distance of the plane in focus along the view axis, m "
        "(default: the distance to look_at)", None, **_POSITIVE),
), "the camera")

RENDER = Table((
    Key("passes", INTEGER, "number of progressive passes", _RENDER.passes, low=1),
    Key("beams_per_pass", INTEGER, "light paths traced per pass", _RENDER.beams_per_pass,
        low=1, high=MAX_BEAMS_PER_PASS),
    Key("radius", NUMBER, "beam radius of pass 1, m", _RENDER.radius, **_POSITIVE),
    Key("alpha", NUMBER, "radius reduction; 1 keeps the radius fixed", _RENDER.alpha, **_UNIT),
    Key("max_bounces", INTEGER, "scattering events a light path may have",
        _RENDER.max_bounces, low=0),
    Key("camera_depth", INTEGER, "mirror and dielectric events a camera path may have (0: "
        "camera rays stop at the first surface)", _RENDER.camera_depth, low=0,
        high=MAX_CAMERA_DEPTH),
    Key("seed", INTEGER, "base seed; pass i draws from the stream (seed, i)", _RENDER.seed,
        low=0),
    Key("kernel", STRING, "1D blur kernel of the beams", _RENDER.kernel, choices=m.KERNELS),
    Key("jitter", BOOLEAN, "move the pixel sample inside the pixel every pass",
        _RENDER.jitter),
    Key("dsm_resolution", INTEGER, "grid media: deep shadow map texels across the longer "
        "image side at pass 1", _RENDER.dsm_resolution, low=1),
    Key("dsm_slices", INTEGER, "grid media: deep shadow map depth samples at pass 1",
        _RENDER.dsm_slices, low=1),
    Key("surface_radius", NUMBER, "surface photons' radius at pass 1, m (default: 0.01 × the "
        "scene's extent)", None, **_POSITIVE),
    Key("surface_alpha", NUMBER, "surface photons' radius reduction", _RENDER.surface_alpha,
        **_UNIT),
    Key("beam_width", STRING, "every beam the radius of pass 1, or each its own from its "
        "photon differential", _RENDER.beam_width, choices=m.BEAM_WIDTHS),
    Key("beam_width_min", NUMBER, "adaptive widths: the smallest at pass 1, m (default: "
        "radius / 4)", None, **_POSITIVE),
    Key("beam_width_max", NUMBER, "adaptive widths: the largest at pass 1, m (default: "
        "4 × radius)", None, **_POSITIVE),
), "progressive photon beam settings")

_POWER = Key("power", VEC3, "flux, W per RGB channel", low=0.0)
APERTURE = Table((
    Key("center", VEC3, "centre of the disk the light enters through, m"),
    Key("radius", NUMBER, "radius of that disk, m", **_POSITIVE),
), "the disk a directional light enters the scene through")

LIGHT = Variants((), {
    "point": Table((Key("position", VEC3, "m"), _POWER), "isotropic point light"),
    "spot": Table((
        Key("position", VEC3, "apex of the cone, m"),
        Key("direction", VEC3, "cone axis (non-zero)"),
        Key("cone_angle", NUMBER, "cone half-angle, degrees", low=0.0, high=90.0,
            low_open=True),
        _POWER,
    ), "hard-edged spot light"),
    "directional": Table((
        Key("direction", VEC3, "direction the light travels (non-zero)"),
        Key("irradiance", VEC3, "W/m² per RGB channel, normal to the direction", low=0.0),
        Key("aperture", TABLE, "the disk the light enters through", table=APERTURE),
    ), "parallel light through an aperture"),
}, "light")

BOX = Table((
    Key("min", VEC3, "lowest corner, m"),
    Key("max", VEC3, "highest corner, m (greater than min on every axis)"),
), "axis-aligned box")

NOISE = Table((
    Key("seed", INTEGER, "noise seed", _NOISE.seed, low=0),
    Key("resolution", VEC3, "voxels per axis (whole numbers)", _NOISE.resolution, low=2),
    Key("frequency", NUMBER, "noise cells across the box", _NOISE.frequency, low=0.0,
        low_open=True, high=1024.0),
    Key("octaves", INTEGER, "fractal octaves", _NOISE.octaves, low=1),
    Key("threshold", NUMBER, "density = max(0, (noise - threshold) / (1 - threshold))",
        _NOISE.threshold, low=0.0, high=1.0, high_open=True),
), "procedural density")

MEDIUM = Variants((
    Key("name", STRING, "unique name shapes refer to the medium by"),
    Key("sigma_a", VEC3, "absorption coefficient, 1/m", low=0.0),
    Key("sigma_s", VEC3, "scattering coefficient, 1/m", low=0.0),
    Key("g", NUMBER, "Henyey-Greenstein asymmetry; > 0 scatters forward", 0.0, **_G),
    Key("box", TABLE, "the box the medium fills (or name it as a closed shape's interior)",
        None, table=BOX),
), {
    "homogeneous": Table((), "uniform coefficients"),
    "grid": Table((
        Key("file", STRING, ".npy density grid (nx, ny, nz), inside the scene's folder", None),
        Key("noise", TABLE, "procedural density instead of a file", None, table=NOISE),
    ), "coefficients scaled by a density grid"),
}, "medium")

MATERIAL = Variants((), {
    "diffuse": Table((Key("albedo", VEC3, "reflectance per RGB channel", m.Diffuse().albedo,
                          low=0.0, high=1.0),), "Lambertian reflector"),
    "mirror": Table((), "perfect specular reflector"),
    "dielectric": Table((Key("ior", NUMBER, "index of refraction, inside / outside",
                             m.Dielectric().ior, **_POSITIVE),), "smooth glass-like interface"),
    "null": Table((), "invisible medium boundary"),
}, "material")

_CENTER = Key("center", VEC3, "m")
SHAPE = Variants((
    Key("material", TABLE, "the surface's material (default: diffuse, albedo 0.8)", None,
        table=MATERIAL),
    Key("interior", STRING, "name of the medium filling the shape (closed shapes only)", None),
), {
    "quad": Table((
        _CENTER,
        Key("normal", VEC3, "the side it faces (non-zero)", (0.0, 1.0, 0.0)),
        Key("size", VEC2, "width and height, m", low=0.0),
        Key("tangent", VEC3, "direction of the width edge (default: any, perpendicular to "
            "the normal)", None),
    ), "rectangle"),
    "sphere": Table((_CENTER, Key("radius", NUMBER, "m", **_POSITIVE)), "sphere"),
    "box": Table(BOX.keys, "axis-aligned solid box"),
    "mesh": Table((
        Key("file", STRING, "OBJ or PLY file, relative to the scene file, inside its folder"),
        Key("translate", VEC3, "m, applied last", (0.0, 0.0, 0.0)),
        Key("scale", VEC3, "applied first; non-zero on every axis", (1.0, 1.0, 1.0)),
        Key("rotate", VEC3, "Euler angles about X, then Y, then Z, degrees",
            (0.0, 0.0, 0.0)),
    ), "triangle mesh"),
}, "shape")

SCENE = Table((
    Key("film", TABLE, "image size", {}, table=FILM),
    Key("camera", TABLE, "the camera", {}, table=CAMERA),
    Key("render", TABLE, "progressive photon beam settings", {}, table=RENDER),
    # The loader reports a scene without lights with its own message (no light: add one).
    Key("light", TABLES, "light sources (at least one)", [], low=1, high=64, table=LIGHT),
    Key("medium", TABLES, "participating media", [], high=64, table=MEDIUM),
    Key("shape", TABLES, "surfaces", [], high=4096, table=SHAPE),
), "a beamviz scene")


# ---------------------------------------------------------------------------------------------
# JSON Schema (draft-07: what the common TOML editor plugins read)

def json_schema() -> dict[str, Any]:
    """The JSON Schema of a scene file, generated from the declarations above."""
    return {"$schema": "http://json-schema.org/draft-07/schema#", "title": "beamviz scene",
            **_layout(SCENE)}


def json_schema_text() -> str:
    """`json_schema()` as the text of docs/scene.schema.json."""
    return json.dumps(json_schema(), indent=2, ensure_ascii=False) + "\n"


def _number(key: Key, json_type: str) -> dict[str, Any]:
    out: dict[str, Any] = {"type": json_type}
    if key.low is not None:
        out["exclusiveMinimum" if key.low_open else "minimum"] = key.low
    if key.high is not None:
        out["exclusiveMaximum" if key.high_open else "maximum"] = key.high
    return out


def _value(key: Key) -> dict[str, Any]:
    if key.kind in (NUMBER, INTEGER):
        return _number(key, key.kind)
    if key.kind == BOOLEAN:
        return {"type": "boolean"}
    if key.kind == STRING:
        return {"type": "string", "enum": list(key.choices)} if key.choices else {"type": "string"}
    if key.kind in (VEC2, VEC3):
        size = 2 if key.kind == VEC2 else 3
        array = {"type": "array", "items": _number(key, NUMBER), "minItems": size,
                 "maxItems": size}
        # A vec3 may be one number standing for all three components.
        return {"anyOf": [_number(key, NUMBER), array]} if size == 3 else array
    assert key.table is not None
    if key.kind == TABLE:
        return _layout(key.table)
    one = _layout(key.table)
    array = {"type": "array", "items": one, "minItems": int(key.low or 0),
             "maxItems": int(key.high or 0)}
    return {"anyOf": [array, one]}  # a single [light] table is an array of one


def _key(key: Key) -> dict[str, Any]:
    out = {"description": key.doc, **_value(key)}
    if key.default is not REQUIRED and key.default is not None:
        out["default"] = list(key.default) if isinstance(key.default, tuple) else key.default
    return out


def _object(keys: dict[str, Key], doc: str) -> dict[str, Any]:
    return {"type": "object", "description": doc,
            "properties": {name: _key(k) for name, k in keys.items()},
            "required": [name for name, k in keys.items()
                         if k.default is REQUIRED or (k.kind == TABLES and k.low)],
            "additionalProperties": False}


def _layout(spec: Table | Variants) -> dict[str, Any]:
    if isinstance(spec, Table):
        return _object(spec.by_name(), spec.doc)
    variants = []
    for kind, table in spec.types.items():
        keys = spec.by_name(kind)
        one = _object(keys, table.doc)
        one["properties"]["type"] = {"description": keys["type"].doc, "const": kind}
        variants.append(one)
    return {"type": "object", "description": spec.doc, "required": ["type"],
            "oneOf": variants}
