"""Mitsuba 3 XML scene -> beamviz scene file: the part of the scene beamviz simulates.

Read: perspective and thinlens sensors (with their hdrfilm size), point, spot and
directional emitters, homogeneous and heterogeneous (gridvolume) media, diffuse, conductor,
dielectric and null BSDFs (twosided unwrapped), obj and ply shapes, rectangles, spheres and
cubes, the integrator's max_depth, and `<default>` parameters. Anything else that changes the
picture (another plugin type, a texture, a property beamviz has no equivalent for) is an
error naming the element, or with `lenient` a warning, the element or property skipped.
Properties that only steer Mitsuba's own rendering (sampler, rfilter, clip planes, ...) are
ignored.

Units follow docs/scene-format.md: a point light's power is 4π × Mitsuba's intensity, a
spot's is 2π(1 − cos θ) × intensity (a hard edge, so `beam_width` must equal
`cutoff_angle`), a medium's σt is `scale` × `sigma_t` and σs is `albedo` × σt. A null cube
that bounds a medium becomes that medium's box; a heterogeneous medium's box is its grid's.
A directional light gets an aperture covering every shape.
"""

from __future__ import annotations

import logging
import math
import os
import re
import struct
import xml.etree.ElementTree as ET
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import tomlkit
from scipy.spatial.transform import Rotation

from beamviz.errors import SceneError
from beamviz.scene import geometry
from beamviz.scene import model as m
from beamviz.scene.load import scene_from_dict

log = logging.getLogger(__name__)

# Mitsuba's named indices of refraction that beamviz scenes are likely to use.
NAMED_IOR = {"vacuum": 1.0, "air": 1.000277, "water": 1.3330, "bk7": 1.5046,
             "acrylic glass": 1.49, "polycarbonate": 1.58, "diamond": 2.419}
# Mitsuba's defaults for the properties read here.
DEFAULT_FILM = (768, 576)
DEFAULT_INT_IOR, DEFAULT_EXT_IOR = "bk7", "air"
# Properties that steer Mitsuba's rendering only, so they change nothing in beamviz.
IGNORED = {
    "sensor": {"near_clip", "far_clip", "medium", "shutter_open", "shutter_close",
               "sampler"},
    "film": {"rfilter", "pixel_format", "component_format", "file_format", "banner",
             "sample_border", "compensate", "crop_offset_x", "crop_offset_y", "crop_width",
             "crop_height"},
    "medium": {"sample_emitters"},
    "shape": {"face_normals", "flip_normals", "flip_tex_coords"},
}


@dataclass
class _Import:
    """What the import has gathered so far, and how it reports an unsupported feature."""

    source: str
    xml_dir: Path
    out_dir: Path
    lenient: bool
    data: dict[str, Any] = field(default_factory=dict)
    grids: dict[str, np.ndarray] = field(default_factory=dict)  # .npy name -> density
    warnings: list[str] = field(default_factory=list)

    def error(self, where: str, problem: str) -> SceneError:
        return SceneError(self.source, where, problem)

    def unsupported(self, where: str, problem: str) -> None:
        """Refuse, or with `lenient` warn and go on without the feature."""
        if not self.lenient:
            raise self.error(where, f"{problem} (--lenient skips it)")
        self.warnings.append(f"{self.source}: {where}: {problem}; skipped")


class _Element:
    """One Mitsuba plugin element: its named properties, read once each (leftovers are
    unsupported, like unknown keys in a scene file)."""

    def __init__(self, node: ET.Element, where: str, ctx: _Import) -> None:
        self.where, self.ctx = where, ctx
        self.type = node.get("type", "")
        self.props: dict[str, ET.Element] = {}
        self.children: list[ET.Element] = []  # nested plugins (or <ref id>) without a name
        for child in node:
            name = child.get("name")
            if name is None:
                self.children.append(child)
            else:
                self.props[name] = child
        self.used: set[str] = set()
        self.used_children: list[ET.Element] = []

    def plugin(self, *tags: str, name: str) -> ET.Element | None:
        """The nested plugin of one of `tags`, unnamed or called `name` (None if none)."""
        for child in self.children:
            if child.tag in tags:
                self.used_children.append(child)
                return child
        child = self.props.get(name)
        if child is not None and child.tag in tags:
            self.used.add(name)
            return child
        return None

    def error(self, name: str, problem: str) -> SceneError:
        return self.ctx.error(f"{self.where}.{name}", problem)

    def has(self, name: str) -> bool:
        return name in self.props

    def get(self, name: str) -> ET.Element | None:
        self.used.add(name)
        return self.props.get(name)

    def value(self, name: str) -> str:
        node = self.get(name)
        assert node is not None
        text = node.get("value")
        if text is None:
            raise self.error(name, f"<{node.tag}> has no value")
        return text

    def number(self, name: str, default: float | None = None) -> float:
        if not self.has(name):
            if default is None:
                raise self.error(name, "is required")
            self.used.add(name)
            return default
        try:
            value = float(self.value(name))
        except ValueError:
            raise self.error(name, f"must be a number, got {self.value(name)!r}") from None
        if not math.isfinite(value):
            raise self.error(name, f"must be finite, got {value}")
        return value

    def string(self, name: str, default: str) -> str:
        return self.value(name) if self.has(name) else default

    def colour(self, name: str, default: tuple[float, ...] | None = None) -> list[float]:
        """An rgb, a float or a one-value spectrum as three numbers."""
        node = self.get(name)
        if node is None:
            if default is None:
                raise self.error(name, "is required")
            return list(default)
        values = (_floats(self, name, self.value(name))
                  if node.tag in ("rgb", "float", "spectrum") and node.get("value") else [])
        if not values or (node.tag == "spectrum" and len(values) != 1):
            # A texture or a spectrum by wavelengths: lenient, the plugin's default colour.
            self.ctx.unsupported(f"{self.where}.{name}", f"a <{node.tag}> is not a colour "
                                 "beamviz reads; give an <rgb>")
            if default is None:
                raise self.error(name, "is required as an <rgb>")
            return list(default)
        if len(values) == 1:
            values *= 3
        if len(values) != 3:
            raise self.error(name, f"needs 3 numbers, got {len(values)}")
        return values

    def vector(self, name: str) -> list[float]:
        node = self.get(name)
        if node is None:
            raise self.error(name, "is required")
        return _xyz(self, name, node, 0.0)

    def transform(self, name: str = "to_world") -> np.ndarray:
        node = self.get(name)
        return np.eye(4) if node is None else _transform(self, name, node)

    def finish(self, category: str) -> None:
        ignored = IGNORED.get(category, set())
        for name, child in self.props.items():
            if name not in self.used and name not in ignored and child.tag not in ignored:
                self.ctx.unsupported(f"{self.where}.{name}",
                                     f"property {name!r} of a {self.type} {category} has no "
                                     "beamviz equivalent")
        for child in self.children:
            if child not in self.used_children and child.tag not in ignored:
                self.ctx.unsupported(self.where, f"a <{child.tag}> inside a {self.type} "
                                                 f"{category} has no beamviz equivalent")


def _floats(element: _Element, name: str, text: str) -> list[float]:
    try:
        values = [float(v) for v in re.split(r"[,\s]+", text.strip()) if v]
    except ValueError:
        raise element.error(name, f"expected numbers, got {text!r}") from None
    if not all(math.isfinite(v) for v in values):
        raise element.error(name, f"numbers must be finite, got {text!r}")
    return values


def _xyz(element: _Element, name: str, node: ET.Element, default: float) -> list[float]:
    if node.get("value") is not None:
        values = _floats(element, name, node.get("value", ""))
        values = values * 3 if len(values) == 1 else values
        if len(values) != 3:
            raise element.error(name, f"needs 3 numbers, got {len(values)}")
        return values
    return _floats(element, name, ",".join(node.get(axis, str(default)) for axis in "xyz"))


def _transform(element: _Element, name: str, node: ET.Element) -> np.ndarray:
    """The 4×4 matrix of a <transform>: each step is applied after the ones before it."""
    try:
        with np.errstate(all="raise"):  # a degenerate lookat or an overflow: the file's error
            return _steps(element, name, node)
    except FloatingPointError as err:
        raise element.error(name, f"is degenerate or not finite ({err})") from None


def _steps(element: _Element, name: str, node: ET.Element) -> np.ndarray:
    out = np.eye(4)
    for step in node:
        mat = np.eye(4)
        try:
            if step.tag == "translate":
                mat[:3, 3] = _xyz(element, name, step, 0.0)
            elif step.tag == "scale":
                mat[:3, :3] = np.diag(_xyz(element, name, step, 1.0))
            elif step.tag == "rotate":
                axis = np.asarray(_xyz(element, name, step, 0.0))
                if not np.linalg.norm(axis) > 0:
                    raise element.error(name, "a rotation needs a non-zero axis")
                angle = math.radians(float(step.get("angle", 0.0)))
                mat[:3, :3] = Rotation.from_rotvec(axis / np.linalg.norm(axis) * angle).as_matrix()
            elif step.tag == "matrix":
                values = _floats(element, name, step.get("value", ""))
                size = {16: 4, 9: 3}.get(len(values))
                if size is None:
                    raise element.error(name, f"a matrix needs 16 or 9 numbers, got {len(values)}")
                mat[:size, :size] = np.reshape(values, (size, size))
            elif step.tag == "lookat":
                mat = geometry.look_at_matrix(*(
                    _floats(element, name, step.get(k, d)) for k, d in
                    (("origin", "0,0,0"), ("target", "0,0,1"), ("up", "0,1,0"))))
            else:
                raise element.error(name, f"<{step.tag}> is not a transform step")
        except (ValueError, ZeroDivisionError, FloatingPointError) as err:
            raise element.error(name, f"bad <{step.tag}>: {err}") from None
        out = mat @ out
    if not np.all(np.isfinite(out)):
        raise element.error(name, "is not finite")
    return out


def _unit(v: np.ndarray) -> list[float]:
    """`v` normalised; a zero vector stays zero, for the loader to refuse by its key."""
    length = float(np.linalg.norm(v))
    return [float(c) / length if length > 0 else float(c) for c in v]


def _point(v) -> list[float]:
    return [float(c) for c in v]


# ---------------------------------------------------------------------------------------------
# Sensor, emitters


def _sensor(e: _Element, ctx: _Import) -> None:
    film = e.plugin("film", name="film")
    width, height = DEFAULT_FILM
    if film is not None:
        f = _Element(film, f"{e.where}.film", ctx)
        width, height = int(f.number("width", width)), int(f.number("height", height))
        f.finish("film")
    to_world = e.transform()
    if np.linalg.det(to_world[:3, :3]) <= 0:
        raise e.error("to_world", "a mirrored sensor transform has no beamviz camera")
    position, up, forward = to_world[:3, 3], to_world[:3, 1], to_world[:3, 2]
    fov = e.number("fov", 90.0) if not e.has("focal_length") else None
    if fov is None:
        raise e.error("focal_length", "give the field of view as 'fov' instead")
    axis = e.string("fov_axis", "x")
    # beamviz's fov is vertical; Mitsuba's is measured along fov_axis.
    across = {"x": width, "y": height, "diagonal": math.hypot(width, height),
              "smaller": min(width, height), "larger": max(width, height)}.get(axis)
    if across is None:
        raise e.error("fov_axis", f"must be x, y, diagonal, smaller or larger, got {axis!r}")
    fov = math.degrees(2 * math.atan(math.tan(math.radians(fov) / 2) * height / across))
    camera: dict[str, Any] = {"position": _point(position), "up": _unit(up), "fov": fov}
    distance = 1.0  # a pinhole has no focus; look_at only gives the view direction
    if e.type == "thinlens":
        distance = e.number("focus_distance")
        camera.update(lens_radius=e.number("aperture_radius"), focus_distance=distance)
    camera["look_at"] = _point(position + distance * forward / np.linalg.norm(forward))
    ctx.data["film"] = {"width": width, "height": height}
    ctx.data["camera"] = camera
    e.finish("sensor")


def _emitter(e: _Element, ctx: _Import) -> dict[str, Any]:
    to_world = e.transform()
    if e.type == "point":
        position = (e.vector("position") if e.has("position") else _point(to_world[:3, 3]))
        power = [4 * math.pi * i for i in e.colour("intensity")]
        return {"type": "point", "position": position, "power": power}
    if e.type == "spot":
        cutoff = e.number("cutoff_angle", 20.0)
        beam_width = e.number("beam_width", 0.75 * cutoff)
        if abs(beam_width - cutoff) > 1e-6 * cutoff:
            ctx.unsupported(f"{e.where}.beam_width", f"a soft edge from beam_width {beam_width:g}"
                            f" to cutoff_angle {cutoff:g}: beamviz's spot has a hard edge at "
                            "cutoff_angle")
        solid_angle = 2 * math.pi * (1 - math.cos(math.radians(cutoff)))
        return {"type": "spot", "position": _point(to_world[:3, 3]),
                "direction": _unit(to_world[:3, 2]), "cone_angle": cutoff,
                "power": [solid_angle * i for i in e.colour("intensity")]}
    direction = e.vector("direction") if e.has("direction") else _unit(to_world[:3, 2])
    # beamviz's aperture is filled in once the shapes are known (`_aim_directional`).
    return {"type": "directional", "direction": _unit(np.asarray(direction, float)),
            "irradiance": e.colour("irradiance")}


# ---------------------------------------------------------------------------------------------
# Media


def _phase(e: _Element, ctx: _Import) -> float:
    node = e.plugin("phase", name="phase")
    if node is None:
        return 0.0
    phase = _Element(node, f"{e.where}.phase", ctx)
    if phase.type == "isotropic":
        g = 0.0
    elif phase.type == "hg":
        g = phase.number("g", 0.8)
    else:
        ctx.unsupported(phase.where, f"a {phase.type!r} phase function (beamviz: isotropic, hg)")
        return 0.0
    phase.finish("phase")
    return g


def _medium(e: _Element, ctx: _Import, name: str) -> dict[str, Any]:
    scale = e.number("scale", 1.0)
    albedo = np.asarray(e.colour("albedo", (0.75, 0.75, 0.75)))
    out: dict[str, Any] = {"name": name, "type": "homogeneous"}
    if e.type == "heterogeneous":
        volume = e.plugin("volume", name="sigma_t")
        if volume is None:
            raise e.error("sigma_t", "a heterogeneous medium needs a gridvolume sigma_t")
        out.update(type="grid", **_grid(_Element(volume, f"{e.where}.sigma_t", ctx), ctx, name))
        sigma_t = np.full(3, scale)
    else:
        sigma_t = scale * np.asarray(e.colour("sigma_t", (1.0, 1.0, 1.0)))
    sigma_s = albedo * sigma_t
    out.update(sigma_a=_point(sigma_t - sigma_s), sigma_s=_point(sigma_s), g=_phase(e, ctx))
    e.finish("medium")
    return out


def _grid(v: _Element, ctx: _Import, name: str) -> dict[str, Any]:
    if v.type != "gridvolume":
        raise ctx.error(v.where, f"a {v.type!r} volume (beamviz reads gridvolume)")
    if v.string("filter_type", "trilinear") != "trilinear":
        ctx.unsupported(f"{v.where}.filter_type", "beamviz interpolates grids trilinearly")
    file = v.string("filename", "")
    if not file:
        raise v.error("filename", "is required (beamviz reads the grid from a .vol file)")
    density = read_vol(ctx.xml_dir / file, ctx.source, f"{v.where}.filename")
    box = _axis_aligned_box(v, v.transform(), (0.0, 1.0))
    npy, k = f"{Path(file).stem}.npy", 1
    while npy in ctx.grids and not np.array_equal(ctx.grids[npy], density):  # a.vol, sub/a.vol
        npy, k = f"{Path(file).stem}_{k}.npy", k + 1
    ctx.grids[npy] = density
    v.finish("volume")
    return {"file": npy, "box": box}


def read_vol(path: Path, source: str, key: str) -> np.ndarray:
    """A one-channel float32 grid from Mitsuba's .vol format (x fastest) as (nx, ny, nz)."""
    try:
        raw = path.read_bytes()
    except OSError as err:
        raise SceneError(source, key, f"cannot read grid file {path} ({err.strerror})") from None
    if len(raw) < 48 or raw[:3] != b"VOL" or raw[3] != 3:
        raise SceneError(source, key, f"{path} is not a version-3 Mitsuba .vol file")
    encoding, nx, ny, nz, channels = struct.unpack("<5i", raw[4:24])
    if encoding != 1 or channels != 1:
        raise SceneError(source, key, f"{path}: beamviz reads one float32 channel, got "
                                      f"encoding {encoding} with {channels} channels")
    if min(nx, ny, nz) < 1 or len(raw) != 48 + 4 * nx * ny * nz:
        raise SceneError(source, key, f"{path}: size does not match its {nx}×{ny}×{nz} header")
    data = np.frombuffer(raw, "<f4", offset=48).reshape(nz, ny, nx)
    return np.ascontiguousarray(data.transpose(2, 1, 0), dtype=np.float32)


def _axis_aligned_box(e: _Element, to_world: np.ndarray, unit: tuple[float, float]
                      ) -> dict[str, list[float]]:
    """The world box of the cube unit³ under `to_world`, which must scale and translate only."""
    linear = to_world[:3, :3]
    if np.abs(linear - np.diag(np.diag(linear))).max() > 1e-9 * np.abs(linear).max():
        raise e.error("to_world", "a rotated or sheared box has no beamviz equivalent")
    corners = np.array([to_world[:3, :3] @ np.full(3, c) + to_world[:3, 3] for c in unit])
    return {"min": _point(corners.min(axis=0)), "max": _point(corners.max(axis=0))}


# ---------------------------------------------------------------------------------------------
# BSDFs, shapes


def _bsdf(node: ET.Element, where: str, ctx: _Import, named: dict[str, ET.Element],
          depth: int = 0) -> dict[str, Any] | None:
    if depth > 2:
        raise ctx.error(where, "bsdfs nested or referenced more than twice deep")
    if node.tag == "ref":
        target = named.get(node.get("id", ""))
        if target is None:
            raise ctx.error(where, f"no bsdf has id {node.get('id')!r}")
        node = target
    e = _Element(node, where, ctx)
    if e.type == "twosided":  # beamviz's surfaces are two-sided already
        inner = e.plugin("bsdf", "ref", name="bsdf")
        e.finish("bsdf")  # a second bsdf (another material for the back) is refused here
        if inner is None:
            raise ctx.error(where, "a twosided bsdf needs a bsdf inside")
        return _bsdf(inner, where, ctx, named, depth + 1)
    if e.type == "diffuse":
        out = {"type": "diffuse", "albedo": e.colour("reflectance", (0.5, 0.5, 0.5))}
    elif e.type == "conductor":
        if e.string("material", "none") != "none":
            ctx.unsupported(f"{where}.material", "a coloured conductor: beamviz's mirror "
                            "reflects all light")
        out = {"type": "mirror"}
    elif e.type == "dielectric":
        out = {"type": "dielectric",
               "ior": _ior(e, "int_ior", DEFAULT_INT_IOR) / _ior(e, "ext_ior", DEFAULT_EXT_IOR)}
    elif e.type == "null":
        out = {"type": "null"}
    else:
        ctx.unsupported(where, f"a {e.type!r} bsdf (beamviz: diffuse, conductor, dielectric, "
                               "null)")
        return None
    e.finish("bsdf")
    return out


def _ior(e: _Element, name: str, default: str) -> float:
    text = e.string(name, default)
    try:
        return float(text)
    except ValueError:
        if text.lower() not in NAMED_IOR:
            raise e.error(name, f"unknown named index of refraction {text!r}; give a number") \
                from None
        return NAMED_IOR[text.lower()]


def _mesh_file(e: _Element, ctx: _Import) -> str:
    file = e.string("filename", "")
    path = (ctx.xml_dir / file).resolve()
    if not file or not path.is_file():
        raise e.error("filename", f"mesh file not found: {ctx.xml_dir / file}")
    relative = Path(os.path.relpath(path, ctx.out_dir.resolve()))
    if relative.parts and relative.parts[0] == "..":
        raise e.error("filename", f"{path} lies outside the output's folder {ctx.out_dir}; "
                                  "write the scene file beside or above its meshes")
    return relative.as_posix()


def _geometry(e: _Element, ctx: _Import) -> dict[str, Any]:
    to_world = e.transform()
    linear, origin = to_world[:3, :3], to_world[:3, 3]
    if e.type in ("obj", "ply"):
        # beamviz: scale, then rotate (fixed X, Y, Z axes), then translate; no shear.
        scale = np.linalg.norm(linear, axis=0)
        if np.linalg.det(linear) < 0:
            scale[0] = -scale[0]
        rotation = linear / scale
        if np.abs(rotation.T @ rotation - np.eye(3)).max() > 1e-6:
            raise e.error("to_world", "a sheared mesh transform has no beamviz equivalent")
        angles = Rotation.from_matrix(rotation).as_euler("xyz", degrees=True)
        return {"type": "mesh", "file": _mesh_file(e, ctx), "translate": _point(origin),
                "scale": _point(scale), "rotate": _point(angles)}
    if e.type == "rectangle":  # [-1, 1]² in the xy-plane, facing +z
        half_w, half_h = linear[:, 0], linear[:, 1]
        if abs(np.dot(half_w, half_h)) > 1e-9 * np.linalg.norm(half_w) * np.linalg.norm(half_h):
            raise e.error("to_world", "a sheared rectangle (a parallelogram) has no beamviz "
                                      "equivalent")
        return {"type": "quad", "center": _point(origin),
                "normal": _unit(np.cross(half_w, half_h)), "tangent": _unit(half_w),
                "size": [2 * float(np.linalg.norm(half_w)), 2 * float(np.linalg.norm(half_h))]}
    if e.type == "sphere":
        center = np.asarray(e.vector("center") if e.has("center") else [0.0, 0.0, 0.0])
        scales = np.linalg.norm(linear, axis=0)
        if np.ptp(scales) > 1e-9 * scales.max():
            raise e.error("to_world", "a non-uniformly scaled sphere has no beamviz equivalent")
        return {"type": "sphere", "center": _point(linear @ center + origin),
                "radius": e.number("radius", 1.0) * float(scales[0])}
    return {"type": "box", **_axis_aligned_box(e, to_world, (-1.0, 1.0))}


# The plugin types read, by element.
SUPPORTED = {
    "sensor": ("perspective", "thinlens"), "emitter": ("point", "spot", "directional"),
    "medium": ("homogeneous", "heterogeneous"),
    "bsdf": ("twosided", "diffuse", "conductor", "dielectric", "null"),
    "shape": ("obj", "ply", "rectangle", "sphere", "cube"),
}


def _shape(e: _Element, ctx: _Import, named: dict[str, ET.Element]) -> dict[str, Any] | None:
    if e.plugin("emitter", name="emitter") is not None:
        ctx.unsupported(e.where, "an area light (beamviz's lights are point, spot and "
                                 "directional)")
        return None
    out = _geometry(e, ctx)
    bsdf = e.plugin("bsdf", "ref", name="bsdf")
    if bsdf is not None:
        material = _bsdf(bsdf, f"{e.where}.bsdf", ctx, named)
        out["material"] = material if material is not None else {"type": "diffuse"}
    else:  # Mitsuba's default surface
        out["material"] = {"type": "diffuse", "albedo": [0.5, 0.5, 0.5]}
    interior, exterior = e.get("interior"), e.get("exterior")
    inside = None if interior is None else interior.get("id", "")
    # The same medium on both sides is no boundary (a quad standing in fog).
    if inside is not None and (exterior is None or exterior.get("id") != inside):
        out["interior"] = inside
    e.finish("shape")
    return out


# ---------------------------------------------------------------------------------------------
# Entry points


def _substitute(root: ET.Element) -> None:
    """Replace $name in attributes by the value of <default name="name" value="..."/>."""
    defaults = {d.get("name", ""): d.get("value", "") for d in root.findall("default")}
    for node in root.iter():
        for attr, text in node.attrib.items():
            if "$" in text:
                node.set(attr, re.sub(r"\$(\w+)", lambda mt: defaults.get(mt[1], mt[0]), text))


def _bounded_media(ctx: _Import, shapes: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """A null cube that alone bounds a medium becomes that medium's box (grid media: it must
    be the grid's box); the other shapes keep their interior."""
    media = {md["name"]: md for md in ctx.data.get("medium", [])}
    kept = []
    for i, shape in enumerate(shapes):
        name = shape.get("interior")
        if name is not None and name not in media:
            raise ctx.error(f"shape[{i}].interior", f"no medium has id {name!r}")
        users = [s for s in shapes if s.get("interior") == name]
        is_box = (shape["type"] == "box" and shape["material"] == {"type": "null"}
                  and len(users) == 1)
        if name is not None and is_box:
            medium = media[name]
            if medium["type"] == "grid" and not np.allclose(
                    [shape["min"], shape["max"]], [medium["box"]["min"], medium["box"]["max"]]):
                raise ctx.error(f"shape[{i}]", f"the cube around grid medium {name!r} is not "
                                               "its grid's box")
            medium.setdefault("box", {"min": shape["min"], "max": shape["max"]})
            continue
        kept.append(shape)
    return kept


def _aim_directional(ctx: _Import) -> None:
    """Give each directional light an aperture that covers every shape."""
    lights = [li for li in ctx.data["light"] if li["type"] == "directional"]
    if not lights:
        return
    corners = []
    for i, shape in enumerate(ctx.data.get("shape", [])):
        model = scene_from_dict({"light": [{"type": "point", "position": [0, 0, 0],
                                            "power": 0}], "shape": [shape]},
                                source=ctx.source, base_dir=ctx.out_dir).shapes[0]
        corners.append(geometry.triangulate(model, ctx.out_dir, source=ctx.source,
                                            key=f"shape[{i}]").triangles.reshape(-1, 3))
    if not corners:
        raise ctx.error("emitter", "a directional light needs shapes to light")
    points = np.concatenate(corners)
    center = 0.5 * (points.min(axis=0) + points.max(axis=0))
    radius = 1.01 * float(np.linalg.norm(points - center, axis=1).max())
    for light in lights:
        light["aperture"] = {"center": _point(center - radius * np.asarray(light["direction"])),
                             "radius": radius}


def scene_data(xml_path: str | os.PathLike, out_dir: str | os.PathLike, *,
               lenient: bool = False) -> tuple[dict[str, Any], dict[str, np.ndarray], list[str]]:
    """The beamviz scene (as the dict a TOML file holds) of a Mitsuba 3 XML file, the density
    grids it refers to (.npy name -> array, to be written into `out_dir`) and the warnings.

    Raises `SceneError` (file, element, problem) on anything it cannot convert."""
    xml_path = Path(xml_path)
    source = str(xml_path)
    try:
        root = ET.parse(xml_path).getroot()
    except FileNotFoundError:
        raise SceneError(source, "", "file not found") from None
    except OSError as err:
        raise SceneError(source, "", f"cannot read the file ({err.strerror})") from None
    except ET.ParseError as err:
        raise SceneError(source, "", f"invalid XML: {err}") from None
    if root.tag != "scene":
        raise SceneError(source, "", f"the root element is <{root.tag}>, expected <scene>")
    _substitute(root)
    ctx = _Import(source, xml_path.parent, Path(out_dir), lenient)
    named = {n.get("id", ""): n for n in root if n.tag == "bsdf" and n.get("id")}
    counts: dict[str, int] = {}
    lights, media, shapes = [], [], []
    sensor_seen = False
    for node in root:
        tag, kind = node.tag, node.get("type", "")
        index = counts[tag] = counts.get(tag, -1) + 1
        where = f"{tag}[{index}]" + (f"#{node.get('id')}" if node.get("id") else "")
        if tag == "default":
            continue
        if tag == "integrator":
            _integrator(_Element(node, where, ctx), ctx)
            continue
        if tag not in SUPPORTED or kind not in SUPPORTED[tag]:
            what = f'<{tag} type="{kind}">' if kind else f"<{tag}>"
            ctx.unsupported(where, f"{what} is not supported" + (
                f"; beamviz imports {', '.join(SUPPORTED[tag])}" if tag in SUPPORTED else ""))
            continue
        if tag == "bsdf":
            continue  # read where shapes refer to them
        element = _Element(node, where, ctx)
        if tag == "sensor":
            if sensor_seen:
                ctx.unsupported(where, "a second sensor (beamviz renders one camera)")
                continue
            sensor_seen = True
            _sensor(element, ctx)
        elif tag == "emitter":
            lights.append(_emitter(element, ctx))
            element.finish("emitter")
        elif tag == "medium":
            media.append(_medium(element, ctx, node.get("id") or f"medium{index}"))
        else:
            shape = _shape(element, ctx, named)
            if shape is not None:
                shapes.append(shape)
    if not sensor_seen:
        raise SceneError(source, "sensor", "the scene has no perspective or thinlens sensor")
    ctx.data.update(light=lights, medium=media)
    ctx.data["shape"] = _bounded_media(ctx, shapes)
    _aim_directional(ctx)
    order = ("film", "camera", "render", "light", "medium", "shape")  # as scene files have it
    return _decimal({k: ctx.data[k] for k in order if k in ctx.data}), ctx.grids, ctx.warnings


def _decimal(node: Any) -> Any:
    """Floats to 12 significant digits: what a matrix product adds beyond that is rounding
    (a box corner at 0.30000000000000004 would overlap a neighbour ending at 0.3)."""
    if isinstance(node, float):
        return float(f"{node:.12g}") + 0.0  # + 0.0: no -0.0
    if isinstance(node, dict):
        return {k: _decimal(v) for k, v in node.items()}
    if isinstance(node, list):
        return [_decimal(v) for v in node]
    return node


def _integrator(e: _Element, ctx: _Import) -> None:
    depth = int(e.number("max_depth", -1))
    # Mitsuba's max_depth counts interactions + 1 (accuracy/mitsuba_scene.mitsuba_max_depth).
    if depth >= 2:
        ctx.data["render"] = {"max_bounces": depth - 2}


def _toml(data: dict[str, Any]) -> str:
    """The scene as TOML laid out like the bundled scenes: [[light]] etc., with their nested
    tables (box, aperture, material) inline."""
    def inline(value: Any) -> Any:
        if not isinstance(value, dict):
            return value
        table = tomlkit.inline_table()
        table.update(value)
        return table

    document = tomlkit.document()
    for key, value in data.items():
        if isinstance(value, list):
            array = tomlkit.aot()
            for item in value:
                array.append(tomlkit.item({k: inline(v) for k, v in item.items()}))
            value = array
        document[key] = value
    return tomlkit.dumps(document)


def import_scene(xml_path: str | os.PathLike, out_path: str | os.PathLike, *,
                 lenient: bool = False, warn: Callable[[str], None] = log.warning) -> m.Scene:
    """Convert a Mitsuba 3 XML scene into the beamviz scene file `out_path` (its density
    grids as .npy files beside it). Nothing is written unless the whole scene converts and
    loads; returns the loaded scene."""
    out_path = Path(out_path)
    data, grids, warnings = scene_data(xml_path, out_path.parent, lenient=lenient)
    written = []
    try:
        for name, grid in grids.items():  # the loader checks the files the scene names
            np.save(out_path.parent / name, grid)
            written.append(out_path.parent / name)
        scene = scene_from_dict(data, source=str(xml_path), base_dir=out_path.parent)
        text = f"# Imported from {Path(xml_path).name} by `beamviz import`.\n\n"
        out_path.write_text(text + _toml(data), encoding="utf-8")
    except BaseException:
        for path in written:
            path.unlink(missing_ok=True)
        raise
    for line in warnings:
        warn(line)
    return scene
