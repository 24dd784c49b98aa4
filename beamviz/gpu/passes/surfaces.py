"""The surface pass: which surface every pixel ray sees first, and the direct light that
leaves it toward the eye (the GPU twin of beamviz/estimators/surface_direct.py).

It owns the scene's visible triangles on the GPU (eye-relative float32, made in float64),
one shadow map per light (built once, the scene and lights being static), the media
regions that the light legs' transmittance is computed against, and two film-sized targets:

- ``distance`` (R32F): distance along each pixel ray from the eye to the first visible
  surface, ``beamviz.tracing.FAR`` where there is none (what the beam pass occludes with);
- ``radiance`` (RGBA32F): direct light leaving diffuse surfaces toward the eye, attenuated
  along the camera ray; alpha is 1 where a surface is seen.

Per frame it runs two raster steps: a visibility pass (passes/surfaces.glsl: depth-tested
triangles writing the ray distance and the triangle index) and a deferred shading pass
(passes/surface_shade.glsl: one full-screen triangle, so each pixel is shaded exactly once
however deep the scene's overdraw).

Shadow maps store the linear distance from the light to the nearest non-NULL surface (every
diffuse, mirror or dielectric surface blocks, as the CPU's shadow rays do): a perspective map
over a spot's cone, a cube (six 90° tiles in a 3 x 2 atlas) for a point light or a spot wider
than `SPOT_CUBE_ANGLE`, an orthographic map over a directional light's aperture disk. Each
map's tiles are sized from the film and the light's seen receivers (`shadow_map_resolution`),
not fixed. The lookup uses a slope-scaled bias (passes/shadow_lookup.glsl), so shadows differ
from the CPU's exact shadow rays only along their edges.

Light-leg transmittance is analytic per fragment: each medium boundary is a region (a box,
or a convex polytope: a sphere's tessellation, which is what the CPU traces), and the
optical depth is the sum of chord × (σt inside − σt outside) over the regions (see
passes/surface_media.glsl). A medium bounded by a mesh cannot be done that way; the pass then
reports ``supported = False`` with ``unsupported_reason``, still writes ``distance`` and
leaves ``radiance`` at 0, so the caller keeps the CPU's surface shading.
"""

from __future__ import annotations

import functools
import re
from collections.abc import Callable
from dataclasses import dataclass

import moderngl
import numpy as np

from beamviz.gpu.camera_uniforms import pixel_ray_uniforms
from beamviz.gpu.grid import GridTextures
from beamviz.gpu.shaders import DefineValue, ShaderLibrary
from beamviz.gpu.targets import CameraTextures, mat4_bytes, to_gl_rows
from beamviz.raycast import MISS, RayEngine
from beamviz.scene import model as m
from beamviz.scene.camera import PinholeCamera
from beamviz.scene.prepare import (
    DIELECTRIC,
    DIFFUSE,
    LIGHT_DIRECTIONAL,
    LIGHT_POINT,
    LIGHT_SPOT,
    MIRROR,
    NULL,
    PreparedScene,
)
from beamviz.tracing import FAR, walk

__all__ = [
    "LIGHT_RECORD_DTYPE",
    "MAX_LIGHTS",
    "MAX_MEDIUM_REGIONS",
    "PLANE_DTYPE",
    "REGION_RECORD_DTYPE",
    "TRIANGLE_RECORD_DTYPE",
    "MediumRegion",
    "ShadowMap",
    "SurfacePass",
    "medium_regions",
    "shadow_map_resolution",
]

# ---------------------------------------------------------------------------------------------
# Layouts shared with GLSL (STYLE.md rule 4): each mirrors one struct, padded as its block
# layout requires; the bindings, units and codes reach GLSL as defines (see `_defines`).

#: passes/surface_common.glsl TriangleRecord, std430 (SSBO TriangleBlock): the geometric
#: normal and the shading normals at the three corners (PreparedScene.vertex_normal).
TRIANGLE_RECORD_DTYPE = np.dtype(
    {
        "names": ["normal", "kind", "albedo", "normal_a", "normal_b", "normal_c"],
        "formats": [
            (np.float32, 3),
            np.int32,
            (np.float32, 3),
            (np.float32, 3),
            (np.float32, 3),
            (np.float32, 3),
        ],
        "offsets": [0, 12, 16, 32, 48, 64],
        "itemsize": 80,
    }
)

#: passes/shadow_lookup.glsl LightRecord, std140 (uniform block LightBlock).
LIGHT_RECORD_DTYPE = np.dtype(
    {
        "names": [
            "position",
            "kind",
            "direction",
            "cos_max",
            "intensity",
            "aperture_radius",
            "map_right",
            "map_scale",
            "map_up",
            "texel_a",
            "map_back",
            "texel_b",
            "map_mode",
            "map_resolution",
        ],
        "formats": [
            (np.float32, 3),
            np.int32,
            (np.float32, 3),
            np.float32,
            (np.float32, 3),
            np.float32,
            (np.float32, 3),
            np.float32,
            (np.float32, 3),
            np.float32,
            (np.float32, 3),
            np.float32,
            np.int32,
            np.int32,
        ],
        "offsets": [0, 12, 16, 28, 32, 44, 48, 60, 64, 76, 80, 92, 96, 100],
        "itemsize": 112,
    }
)

#: passes/surface_media.glsl RegionRecord, std140 (uniform block RegionBlock).
REGION_RECORD_DTYPE = np.dtype(
    {
        "names": ["lo", "kind", "hi", "radius", "sigma_t", "plane_first", "plane_count"],
        "formats": [
            (np.float32, 3),
            np.int32,
            (np.float32, 3),
            np.float32,
            (np.float32, 3),
            np.int32,
            np.int32,
        ],
        "offsets": [0, 12, 16, 28, 32, 44, 48],
        "itemsize": 64,
    }
)

#: passes/surface_media.glsl planes[], std430 vec4 (SSBO PlaneBlock).
PLANE_DTYPE = np.dtype([("normal", np.float32, 3), ("offset", np.float32)])

POSITION_LOCATION = 0
TRIANGLE_BINDING, PLANE_BINDING, VERTEX_BINDING = 0, 1, 2  # shader storage blocks
LIGHT_BINDING, REGION_BINDING = 0, 1  # uniform blocks
DISTANCE_UNIT, TRIANGLE_UNIT, CAMERA_DEPTH_UNIT, GRID_DEPTH_UNIT, SHADOW_UNIT = 0, 1, 2, 3, 4
# Light-space grid maps follow the shadow maps' units: LIGHT_DEPTH_UNIT = SHADOW_UNIT + lights.

MAX_LIGHTS = 8  # size of the light block and of the shadow sampler array
MAX_MEDIUM_REGIONS = 8  # size of the region block

MAP_PERSPECTIVE, MAP_CUBE, MAP_ORTHOGRAPHIC = 0, 1, 2
REGION_BOX, REGION_POLYTOPE = 0, 1

#: Spots wider than this (half-angle, degrees) get a cube map: one perspective map over a
#: cone this wide already spends most of its texels off-axis.
SPOT_CUBE_ANGLE = 60.0

#: Bounds of a shadow-map tile's side [texels] when the pass sizes it from the film (see
#: `shadow_map_resolution`): the floor keeps some outline on films of a few pixels, the cap is
#: the fixed size every map had before (a cube's 3 x 2 atlas of it is 100 MB of R32F).
SHADOW_MIN_RESOLUTION = 64
SHADOW_MAX_RESOLUTION = 2048
#: Shadow-map texels per pixel footprint across a receiver. The shadow outline moves by up
#: to half a texel, flipping the pixels whose sample lies that close to it: at 128² the
#: spotlight_fog golden's relative RMSE against 2048² maps is 1.1e-2 at 1 texel per pixel
#: (256² map), 5.3e-3 at 2 (512²) and 3.2e-4 at 4 (1024²), against its tolerance of 1e-3;
#: at 64² (the golden scenes' anchor to the CPU reference, whose shadow rays are exact) the
#: worst 8×8 block is 1.38 % off at 4 texels per pixel (512² map), within its 1 % at 8.
TEXELS_PER_PIXEL = 8.0
#: Camera rays per image side that sample the seen receivers for that estimate.
FOOTPRINT_RAYS = 64
#: Fraction of the sampled receivers that get at least one texel per pixel (the rest, seen
#: at grazing angles from the light, would each ask for the cap).
FOOTPRINT_QUANTILE = 0.95

#: Cube faces: (forward, up) per face f = 2 * axis + (component < 0); the lookup in
#: passes/shadow_lookup.glsl picks f by the major axis and reads the rows from `_cube_basis`.
CUBE_FACES = (
    ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0)),
    ((-1.0, 0.0, 0.0), (0.0, 1.0, 0.0)),
    ((0.0, 1.0, 0.0), (0.0, 0.0, 1.0)),
    ((0.0, -1.0, 0.0), (0.0, 0.0, 1.0)),
    ((0.0, 0.0, 1.0), (0.0, 1.0, 0.0)),
    ((0.0, 0.0, -1.0), (0.0, 1.0, 0.0)),
)
CUBE_ATLAS = (3, 2)  # tiles across, tiles up

#: Entries of one block of the convexity check in `_polytope` (8 MB of float64).
_POLYTOPE_BLOCK = 1 << 20

_LABEL_RE = re.compile(r"^(shape|medium)\[(\d+)\]")


def _basis(forward: np.ndarray, up_hint: np.ndarray) -> np.ndarray:
    """Rotation (3, 3) whose rows are right, up, back (= -forward): world -> view axes."""
    forward = forward / np.linalg.norm(forward)
    right = np.cross(forward, up_hint)
    if np.linalg.norm(right) < 1e-6:
        right = np.cross(forward, np.array([1.0, 0.0, 0.0]))
        if np.linalg.norm(right) < 1e-6:
            right = np.cross(forward, np.array([0.0, 0.0, 1.0]))
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    return np.stack([right, up, -forward])


def _cube_basis() -> np.ndarray:
    """Rows (6, 3, 3) of every cube face's rotation."""
    return np.stack([_basis(np.array(f), np.array(u)) for f, u in CUBE_FACES])


def _perspective(tan_half: float, near: float, far: float) -> np.ndarray:
    """Square OpenGL perspective matrix with tan(half-angle) = tan_half."""
    proj = np.zeros((4, 4))
    proj[0, 0] = proj[1, 1] = 1.0 / tan_half
    proj[2, 2] = -(far + near) / (far - near)
    proj[2, 3] = -2.0 * far * near / (far - near)
    proj[3, 2] = -1.0
    return proj


def _orthographic(half_width: float, far: float) -> np.ndarray:
    """OpenGL orthographic matrix over [-w, w]^2 and view depth 0..far (near plane at 0)."""
    proj = np.eye(4)
    proj[0, 0] = proj[1, 1] = 1.0 / half_width
    proj[2, 2] = -2.0 / far
    proj[2, 3] = -1.0
    return proj


def _view(rotation: np.ndarray) -> np.ndarray:
    view = np.eye(4)
    view[:3, :3] = rotation
    return view


def _set(program: moderngl.Program, name: str, value: object) -> None:
    """Set a uniform the driver kept (it drops those a variant of the program never reads)."""
    if name in program:
        program[name].value = value


def _write(program: moderngl.Program, name: str, data: np.ndarray) -> None:
    if name in program:
        program[name].write(np.ascontiguousarray(data, np.float32).tobytes())


# ---------------------------------------------------------------------------------------------
# Media regions


@dataclass(frozen=True)
class MediumRegion:
    """The inside of one medium boundary, as the shading pass sees it.

    kind : REGION_BOX or REGION_POLYTOPE.
    lo, hi : (3,) float64, box corners (box); for a polytope `lo` is its centre.
    radius : radius of a sphere about `lo` that holds the polytope (0 for a box).
    sigma_t : (3,) float64, σt inside minus σt outside, 1/m.
    planes : (P, 4) float64, (unit outward normal, offset from the centre); inside where
        n·(x - lo) <= offset (empty for a box).
    label : the boundary surface's label, e.g. "medium[0].box" or "shape[2]".
    """

    kind: int
    lo: np.ndarray
    hi: np.ndarray
    radius: float
    sigma_t: np.ndarray
    planes: np.ndarray
    label: str


def _polytope(
    tris: np.ndarray, normals: np.ndarray, center: np.ndarray, label: str
) -> tuple[np.ndarray, float] | str:
    """Planes (P, 4) and a bounding radius of the convex solid bounded by `tris`, or why the
    triangles are not one."""
    rel = tris - center
    offsets = np.einsum("tc,tc->t", normals, rel[:, 0])
    vertices = np.unique(rel.reshape(-1, 3), axis=0)  # a mesh's corners are shared
    radius = float(np.linalg.norm(vertices, axis=1).max())
    tol = 1e-9 * radius
    not_convex = f"{label} does not bound a convex solid around its centre"
    if np.any(offsets <= 0):
        return not_convex
    # Every corner inside every face's plane, checked a block of planes at a time: the whole
    # (corners x planes) table of a 5120-face icosphere would be 600 MB at once.
    block = max(1, _POLYTOPE_BLOCK // len(vertices))
    for first in range(0, len(normals), block):
        planes = slice(first, first + block)
        if np.any(vertices @ normals[planes].T > offsets[None, planes] + tol):
            return not_convex
    return np.concatenate([normals, offsets[:, None]], axis=1), radius * (1.0 + 1e-5)


def _inside_mesh(tris: np.ndarray, point: np.ndarray) -> bool:
    """Parity of the crossings of a ray from `point` with the closed surface `tris`."""
    engine = RayEngine(tris)
    direction = np.array([0.5773502691896258, 0.5831237718815221, 0.5714910599372694])
    direction /= np.linalg.norm(direction)
    extent = float(np.ptp(tris.reshape(-1, 3), axis=0).max()) or 1.0
    origin = np.asarray(point, float)[None].copy()
    crossings = 0
    for _ in range(len(tris) + 1):
        t, tri = engine.intersect(origin, direction[None])
        if tri[0] == MISS:
            break
        crossings += 1
        origin = origin + direction * (t[0] + 1e-7 * extent)
    return crossings % 2 == 1


def medium_regions(prepared: PreparedScene) -> tuple[tuple[MediumRegion, ...], str | None]:
    """The regions whose chords give a light leg's optical depth, or why there are none.

    Every surface whose two sides hold media of different σt bounds a region. Boundaries of
    NULL material (medium boxes, a sphere of fog) are crossed by light legs, so they must be
    modelled: boxes and spheres (convex polytopes) can be; meshes cannot, and the reason
    says so. Grid media are left to the light-space deep shadow maps. Opaque boundaries
    (diffuse, mirror, dielectric)
    stop every leg that would cross them (the shadow test), so with the camera outside them
    no seen point lies inside and they add nothing: they are dropped. With the camera inside
    one they are modelled like the rest. The camera is the prepared scene's; a pass whose
    camera moves into an opaque closed shape later keeps the regions chosen here.

    Returns
    -------
    regions : tuple of MediumRegion (empty when a reason is given)
    reason : None, or why this scene's light legs cannot be done analytically
    """
    return regions_seen_from(boundary_regions(prepared), prepared)


@dataclass(frozen=True)
class BoundaryRegion:
    """A boundary between media of different σt, as `medium_regions` models it, before the
    camera is placed: `region` (or why it cannot be one), whether it is opaque, and how to
    tell whether a point is inside it (`inside`)."""

    region: MediumRegion | str
    opaque: bool
    inside: Callable[[np.ndarray], bool]


def boundary_regions(prepared: PreparedScene) -> tuple[BoundaryRegion, ...] | str:
    """The camera-independent part of `medium_regions` (the polytopes' planes are the costly
    part), or why a boundary cannot be modelled."""
    scene = prepared.scene
    surfaces = prepared.surfaces
    media = prepared.media
    # Grid media vary inside their box: their part of a light leg comes from the light-space
    # deep shadow maps (passes/surface_grid.glsl), so here they count as vacuum.
    sigma = np.concatenate([media.sigma_t_uniform, np.zeros((1, 3))])  # index -1: vacuum
    out: list[BoundaryRegion] = []
    for s, label in enumerate(surfaces.labels):
        back, front = surfaces.back_medium[s], surfaces.front_medium[s]
        diff = sigma[back] - sigma[front]
        if not np.any(diff != 0):
            continue
        mask = prepared.triangle_surface == s
        tris, normals = prepared.triangles[mask], prepared.triangle_normal[mask]
        match = _LABEL_RE.match(label)
        assert match is not None, f"unexpected surface label {label!r}"
        index = int(match.group(2))
        if match.group(1) == "medium":
            geometry: object = scene.media[index].box
        else:
            geometry = scene.shapes[index].geometry
        region: MediumRegion | str
        inside: Callable[[np.ndarray], bool]
        if isinstance(geometry, m.AABB | m.BoxShape):
            lo, hi = np.asarray(geometry.min, float), np.asarray(geometry.max, float)
            inside = functools.partial(_inside_box, lo, hi)
            region = MediumRegion(REGION_BOX, lo, hi, 0.0, diff, np.zeros((0, 4)), label)
        elif isinstance(geometry, m.Sphere):
            center = np.asarray(geometry.center, float)
            poly = _polytope(tris, normals, center, label)
            if isinstance(poly, str):
                return poly
            planes, radius = poly
            inside = functools.partial(_inside_planes, center, planes)
            region = MediumRegion(REGION_POLYTOPE, center, center, radius, diff, planes, label)
        else:
            inside = functools.partial(_inside_mesh, tris)
            region = (
                f"{_side_names(prepared, s)} bounded by the mesh of {label}: light-leg "
                "transmittance through a mesh boundary has no analytic form on the GPU"
            )
        out.append(BoundaryRegion(region, bool(surfaces.kind[s] != NULL), inside))
    return tuple(out)


def regions_seen_from(
    boundaries: tuple[BoundaryRegion, ...] | str, prepared: PreparedScene
) -> tuple[tuple[MediumRegion, ...], str | None]:
    """`medium_regions` for `prepared`'s camera, from its `boundary_regions`."""
    if isinstance(boundaries, str):
        return (), boundaries
    eye = prepared.camera.position
    regions: list[MediumRegion] = []
    for boundary in boundaries:
        if boundary.opaque and not boundary.inside(eye):
            continue  # opaque, and the camera outside it: no visible leg crosses it
        if isinstance(boundary.region, str):
            return (), boundary.region
        regions.append(boundary.region)
    if len(regions) > MAX_MEDIUM_REGIONS:
        raise ValueError(
            f"{prepared.scene.source}: {len(regions)} medium boundaries "
            f"({', '.join(r.label for r in regions)}) exceed the surface pass's cap of "
            f"{MAX_MEDIUM_REGIONS}; render with the CPU surface shading or merge media"
        )
    return tuple(regions), None


def _inside_box(lo: np.ndarray, hi: np.ndarray, point: np.ndarray) -> bool:
    return bool(np.all((point > lo) & (point < hi)))


def _inside_planes(center: np.ndarray, planes: np.ndarray, point: np.ndarray) -> bool:
    return not np.any(planes[:, :3] @ (point - center) > planes[:, 3])


def _side_names(prepared: PreparedScene, surface: int) -> str:
    """What lies on each side of a surface, for messages, e.g.
    "medium 'fog' (inside) and vacuum (outside) are"."""
    names = prepared.media.names

    def name(i: int) -> str:
        return f"medium {names[i]!r}" if i >= 0 else "vacuum"

    inside = name(int(prepared.surfaces.back_medium[surface]))
    outside = name(int(prepared.surfaces.front_medium[surface]))
    return f"{inside} (inside) and {outside} (outside) are"


# ---------------------------------------------------------------------------------------------
# Shadow maps


@dataclass
class ShadowMap:
    """One light's shadow map: an R32F texture of linear light distances (FAR: no surface).

    mode : MAP_PERSPECTIVE (spot), MAP_CUBE (point; 3 x 2 tiles) or MAP_ORTHOGRAPHIC
        (directional: distance from the aperture plane along the light's direction).
    resolution : texels per tile side.
    rotation : (3, 3) rows right, up, back of the map's view (identity for a cube).
    scale : tan of the half-angle (perspective, cube) or the half-width in m (orthographic).
    texel_a, texel_b : one texel's world footprint at light distance d is texel_a + texel_b d.
    depth_range : distances beyond this [m] are not stored.
    """

    texture: moderngl.Texture
    mode: int
    resolution: int
    rotation: np.ndarray
    scale: float
    texel_a: float
    texel_b: float
    depth_range: float

    def read(self) -> np.ndarray:
        """The whole map (rows, cols) float32, GL rows (bottom first), for inspection."""
        width, height = self.texture.size
        return np.frombuffer(self.texture.read(), np.float32).reshape(height, width).copy()

    def release(self) -> None:
        self.texture.release()


def _corners(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    return np.array(
        [[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
    )


def _map_mode(prepared: PreparedScene, light: int) -> int:
    kind = int(prepared.lights.kind[light])
    if kind == LIGHT_DIRECTIONAL:
        return MAP_ORTHOGRAPHIC
    cos_max = float(prepared.lights.cos_max[light])
    if kind == LIGHT_SPOT and np.degrees(np.arccos(cos_max)) <= SPOT_CUBE_ANGLE:
        return MAP_PERSPECTIVE
    return MAP_CUBE


def _map_scale(prepared: PreparedScene, light: int, mode: int) -> float:
    """tan of the tile's half-angle (perspective, cube) or its half-width in m (ortho),
    before the one-texel margin."""
    if mode == MAP_ORTHOGRAPHIC:
        return float(prepared.lights.aperture_radius[light])
    if mode == MAP_PERSPECTIVE:
        cos_max = float(prepared.lights.cos_max[light])
        return float(np.sqrt(1.0 - cos_max * cos_max) / cos_max)
    return 1.0


def _seen_receivers(prepared: PreparedScene) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Diffuse surface points the camera sees, sampled on a grid of at most FOOTPRINT_RAYS
    pixel rays per side: points (N, 3), unit normals (N, 3), and each point's pixel
    footprint [m] (the width one pixel covers there, across the camera ray)."""
    cam = prepared.camera
    nx, ny = min(cam.width, FOOTPRINT_RAYS), min(cam.height, FOOTPRINT_RAYS)
    x, y = np.meshgrid((np.arange(nx) + 0.5) * cam.width / nx,
                       (np.arange(ny) + 0.5) * cam.height / ny)
    dirs = cam.directions_at(x.ravel(), y.ravel())
    origins = np.broadcast_to(cam.position, dirs.shape)
    start = np.full(len(dirs), prepared.camera_medium)
    hits = walk(prepared, np.ascontiguousarray(origins), dirs, start)
    seen = hits.end_triangle != MISS
    seen[seen] = prepared.surfaces.kind[prepared.triangle_surface[hits.end_triangle[seen]]] \
        == DIFFUSE
    t = hits.end_t[seen]
    points = cam.position + dirs[seen] * t[:, None]
    normals = prepared.triangle_normal[hits.end_triangle[seen]]
    # A pixel subtends 2 tan(fov/2) / H radians at the image centre (camera.directions_at).
    cos_c = np.abs(np.einsum("nc,nc->n", normals, dirs[seen]))
    pixel = t * (2.0 * cam.tan_half_fov / cam.height) / np.maximum(cos_c, 1e-3)
    return points, normals, pixel


def shadow_map_resolution(prepared: PreparedScene, light: int) -> int:
    """Texels per side of light `light`'s shadow-map tile: enough for TEXELS_PER_PIXEL texels
    per pixel over the diffuse receivers the film sees inside the light's map (FOOTPRINT_QUANTILE of
    them), rounded up to a power of two and held to [SHADOW_MIN_RESOLUTION,
    SHADOW_MAX_RESOLUTION].

    A texel of a tile with N texels per side covers 2·scale·d/N across the light ray at light
    distance d (perspective, cube; 2·scale/N orthographic); on the surface that is divided
    by cos θ_light, a pixel's footprint by cos θ_camera. So a receiver asks for
    N ≥ 2·scale·d / (cos θ_light · pixel footprint) per texel per pixel: a small film (big
    pixels) or a light whose footprint fills little of the image gets a small map, where a
    fixed size spent the same memory on a 64² film as on a 2048² one. A light whose seen
    receivers all fall between the sampled rays covers less than one sample cell, i.e. at
    most width / FOOTPRINT_RAYS pixels across, which the floor's texels already exceed.
    The camera is the prepared scene's: the maps are built once, so a camera that later
    moves closer (the viewer) sees coarser shadow edges.
    """
    points, normals, pixel = _seen_receivers(prepared)
    lights = prepared.lights
    mode = _map_mode(prepared, light)
    scale = _map_scale(prepared, light, mode)
    axis = lights.direction[light]
    if mode == MAP_ORTHOGRAPHIC:
        along = (points - lights.position[light]) @ axis
        across = points - lights.position[light] - along[:, None] * axis
        inside = (along > 0) & (np.linalg.norm(across, axis=1) <= scale)
        to_light = np.broadcast_to(-axis, points.shape)
        span = np.full(len(points), 2.0 * scale)
    else:
        rel = points - lights.position[light]
        distance = np.linalg.norm(rel, axis=1)
        to_light = -rel / np.maximum(distance, 1e-30)[:, None]
        inside = distance > 0
        if mode == MAP_PERSPECTIVE:
            inside &= -to_light @ axis >= float(lights.cos_max[light])
        span = 2.0 * scale * distance
    cos_l = np.abs(np.einsum("nc,nc->n", normals, to_light))
    need = span / (np.maximum(cos_l, 1e-3) * pixel)
    need = need[inside]
    if not len(need):
        return SHADOW_MIN_RESOLUTION
    texels = TEXELS_PER_PIXEL * float(np.quantile(need, FOOTPRINT_QUANTILE))
    texels = 2 ** int(np.ceil(np.log2(max(texels, 1.0))))
    return int(np.clip(texels, SHADOW_MIN_RESOLUTION, SHADOW_MAX_RESOLUTION))


def _build_shadow_map(
    ctx: moderngl.Context,
    program: moderngl.Program,
    prepared: PreparedScene,
    light: int,
    triangles: np.ndarray,
    resolution: int,
    max_texture: int,
) -> ShadowMap:
    """Render light `light`'s map of `triangles` (T, 3, 3) float64 (see ShadowMap)."""
    lights = prepared.lights
    origin = lights.position[light]
    axis = lights.direction[light]
    corners = _corners(*prepared.bounds)
    extent = max(prepared.extent, 1e-6)
    mode = _map_mode(prepared, light)
    cols, rows = CUBE_ATLAS if mode == MAP_CUBE else (1, 1)
    resolution = int(min(resolution, max_texture // cols, max_texture // rows))

    # One texel of margin on each side, so every receiver inside the cone or the aperture
    # disk projects strictly inside the map.
    margin = 1.0 + 2.0 / resolution
    if mode == MAP_ORTHOGRAPHIC:
        along = (corners - origin) @ axis
        depth_range = max(float(along.max()), 0.0) * 1.01 + 1e-6 * extent
        scale = _map_scale(prepared, light, mode) * margin
        rotation = _basis(axis, np.array([0.0, 1.0, 0.0]))
        projection = _orthographic(scale, depth_range)
        tiles = [(rotation, (0, 0))]
        texel_a, texel_b = 2.0 * scale / resolution, 0.0
    else:
        depth_range = float(np.linalg.norm(corners - origin, axis=1).max()) * 1.01 + 1e-6 * extent
        near = 1e-6 * depth_range
        if mode == MAP_PERSPECTIVE:
            scale = _map_scale(prepared, light, mode) * margin
            rotation = _basis(axis, np.array([0.0, 1.0, 0.0]))
            tiles = [(rotation, (0, 0))]
        else:
            scale = 1.0
            rotation = np.eye(3)
            tiles = [(face, (f % cols, f // cols)) for f, face in enumerate(_cube_basis())]
        projection = _perspective(scale, near, depth_range)
        texel_a, texel_b = 0.0, 2.0 * scale / resolution

    size = (cols * resolution, rows * resolution)
    texture = ctx.texture(size, 1, dtype="f4")
    texture.filter = (moderngl.NEAREST, moderngl.NEAREST)
    depth = ctx.depth_renderbuffer(size)
    fbo = ctx.framebuffer(color_attachments=[texture], depth_attachment=depth)
    # Light-relative positions, made in float64 (theory.md 4.4, as the camera's are).
    positions = np.ascontiguousarray((triangles - origin).reshape(-1, 3), np.float32)
    buffer = ctx.buffer(positions.tobytes()) if len(positions) else None
    vao = ctx.vertex_array(program, [(buffer, "3f", "in_position")]) if buffer else None
    try:
        fbo.viewport = (0, 0, *size)
        fbo.use()
        fbo.clear(FAR, FAR, FAR, FAR, depth=1.0)
        ctx.enable(moderngl.DEPTH_TEST)
        ctx.disable(moderngl.CULL_FACE | moderngl.BLEND)
        ctx.depth_func = "<"
        program["u_orthographic"].value = mode == MAP_ORTHOGRAPHIC
        program["u_depth_range"].value = depth_range
        _set(program, "u_axis", tuple(axis))
        if vao is not None:
            for tile_rotation, (tx, ty) in tiles:
                program["u_light_to_clip"].write(mat4_bytes(projection @ _view(tile_rotation)))
                fbo.viewport = (tx * resolution, ty * resolution, resolution, resolution)
                fbo.use()
                vao.render(moderngl.TRIANGLES)
    finally:
        ctx.disable(moderngl.DEPTH_TEST)
        ctx.detect_framebuffer(0).use()
        for obj in (vao, buffer, fbo, depth):
            if obj is not None:
                obj.release()
    return ShadowMap(texture, mode, resolution, rotation, scale, texel_a, texel_b, depth_range)


# ---------------------------------------------------------------------------------------------
# The pass


class SurfacePass:
    """Visibility and direct surface light of the film's pixel rays (see the module docstring).

    Parameters
    ----------
    ctx, shaders
        The context and the shader library.
    prepared
        The scene; its triangles, surfaces, lights and media are uploaded once.
    shadow_resolution
        Texels per side of each shadow-map tile (a cube has six tiles); by default each
        light's is sized from the film (`shadow_map_resolution`). Lowered if the map would
        exceed the driver's largest texture.

    Attributes
    ----------
    supported : bool
        False when the scene's light legs cannot be done on the GPU (a mesh-bounded medium);
        `radiance` then stays 0 and `unsupported_reason` says why. `distance` is always valid.
    distance : moderngl.Texture
        R32F, film-sized (GL rows, bottom first): distance to the first visible surface, FAR
        where none.
    radiance : moderngl.Texture
        RGBA32F, film-sized: direct light toward the eye (rgb), 1 where a surface is seen (a).
    shadow_maps : tuple of ShadowMap, one per light (empty when not supported).
    regions : tuple of MediumRegion used for light-leg transmittance.
    """

    def __init__(
        self,
        ctx: moderngl.Context,
        shaders: ShaderLibrary,
        prepared: PreparedScene,
        *,
        shadow_resolution: int | None = None,
    ) -> None:
        if prepared.lights.count > MAX_LIGHTS:
            raise ValueError(
                f"{prepared.scene.source}: {prepared.lights.count} lights exceed "
                f"the surface pass's cap of {MAX_LIGHTS}"
            )
        if shadow_resolution is not None and shadow_resolution < 1:
            raise ValueError(f"shadow_resolution must be >= 1, got {shadow_resolution}")
        self.ctx = ctx
        self.prepared = prepared
        cam = prepared.camera
        self.size = (cam.width, cam.height)

        visible = prepared.surfaces.kind[prepared.triangle_surface] != NULL
        self.triangles = prepared.triangles[visible]  # (T, 3, 3) float64, world
        if len(self.triangles) >= 2**24:
            raise ValueError(
                f"{len(self.triangles)} triangles: the triangle index target "
                "holds exact indices only below 2^24"
            )
        self.triangle_count = len(self.triangles)
        surface = prepared.triangle_surface[visible]
        records = np.zeros(max(self.triangle_count, 1), TRIANGLE_RECORD_DTYPE)
        records["normal"][: self.triangle_count] = prepared.triangle_normal[visible]
        records["kind"][: self.triangle_count] = prepared.surfaces.kind[surface]
        records["albedo"][: self.triangle_count] = prepared.surfaces.albedo[surface]
        corner_normals = prepared.vertex_normal[visible]
        for corner, name in enumerate(("normal_a", "normal_b", "normal_c")):
            records[name][: self.triangle_count] = corner_normals[:, corner]
        self.triangle_records = ctx.buffer(records.tobytes())
        if self.triangle_count:
            lo = self.triangles.reshape(-1, 3).min(0)
            hi = self.triangles.reshape(-1, 3).max(0)
            self._geometry_corners = _corners(lo, hi)
        else:
            self._geometry_corners = np.zeros((1, 3))

        self._boundaries = boundary_regions(prepared)
        regions, reason = regions_seen_from(self._boundaries, prepared)
        self.supported = reason is None
        self.unsupported_reason = reason
        self.regions = regions
        planes = [r.planes for r in regions if r.kind == REGION_POLYTOPE]
        first, self._plane_ranges = 0, []
        for r in regions:
            self._plane_ranges.append((first, len(r.planes)))
            first += len(r.planes)
        plane_rows = np.zeros(max(first, 1), PLANE_DTYPE)
        if planes:
            stacked = np.concatenate(planes)
            plane_rows["normal"][:first] = stacked[:, :3]
            plane_rows["offset"][:first] = stacked[:, 3]
        self.planes = ctx.buffer(plane_rows.tobytes())

        defines = self._defines()
        self.grid: GridTextures | None = None  # set by the backend for grid media
        if prepared.media.heterogeneous.any():
            defines["GRID_MEDIA"] = None
        self.visibility_program = shaders.program(ctx, "passes/surfaces.glsl", defines)
        self.shade_program = shaders.program(ctx, "passes/surface_shade.glsl", defines)
        self.shadow_program = shaders.program(
            ctx, "passes/shadow_depth.glsl", {"POSITION_LOCATION": POSITION_LOCATION}
        )

        # Film-sized targets: the visibility pass writes distance and triangle index.
        width, height = self.size
        self.distance = ctx.texture((width, height), 1, dtype="f4")
        self.triangle_index = ctx.texture((width, height), 1, dtype="f4")
        self.radiance = ctx.texture((width, height), 4, dtype="f4")
        for tex in (self.distance, self.triangle_index, self.radiance):
            tex.filter = (moderngl.NEAREST, moderngl.NEAREST)
        self._depth = ctx.depth_renderbuffer((width, height))
        self.visibility_fbo = ctx.framebuffer(
            color_attachments=[self.distance, self.triangle_index], depth_attachment=self._depth
        )
        self.radiance_fbo = ctx.framebuffer(color_attachments=[self.radiance])

        self._eye: np.ndarray | None = None
        self.positions: moderngl.Buffer | None = None
        self.visibility_vao: moderngl.VertexArray | None = None
        self.shade_vao = ctx.vertex_array(self.shade_program, [])
        self.light_block = ctx.buffer(
            reserve=max(prepared.lights.count, 1) * LIGHT_RECORD_DTYPE.itemsize
        )
        self.region_block = ctx.buffer(reserve=max(len(regions), 1) * REGION_RECORD_DTYPE.itemsize)
        self._upload_positions(cam.position)

        # Shadow maps, once: the scene and its lights do not move; none where no diffuse
        # surface can receive direct light (the plan's shadow_maps stage).
        self._forced_resolution = shadow_resolution
        self.shadow_maps: tuple[ShadowMap, ...] = ()
        if self.supported and bool(np.any(prepared.surfaces.kind == DIFFUSE)):
            max_texture = int(ctx.info["GL_MAX_TEXTURE_SIZE"])
            self.shadow_maps = tuple(
                _build_shadow_map(
                    ctx,
                    self.shadow_program,
                    prepared,
                    i,
                    self.triangles,
                    shadow_resolution or shadow_map_resolution(prepared, i),
                    max_texture,
                )
                for i in range(prepared.lights.count)
            )

    def adopt(self, prepared: PreparedScene) -> bool:
        """Take `prepared`, another view of the same world at the same film size, keeping
        every GL resource (triangles, lights, regions, shadow maps), where nothing here
        depends on what changed: False (and nothing changed) where the camera moved into or
        out of an opaque boundary between media (the regions change) or a shadow map would
        now be sized differently (`shadow_map_resolution`), so the result always equals a pass
        built for `prepared` from scratch."""
        cam = prepared.camera
        if prepared.engine is not self.prepared.engine or (cam.width, cam.height) != self.size:
            return False
        regions, reason = regions_seen_from(self._boundaries, prepared)
        if reason != self.unsupported_reason or len(regions) != len(self.regions) or any(
            a is not b for a, b in zip(regions, self.regions, strict=True)
        ):
            return False  # the camera moved into or out of an opaque boundary
        if self._forced_resolution is None and any(
            smap.resolution != shadow_map_resolution(prepared, i)
            for i, smap in enumerate(self.shadow_maps)
        ):
            return False
        self.prepared = prepared
        return True

    def _defines(self) -> dict[str, DefineValue]:
        return {
            "POSITION_LOCATION": POSITION_LOCATION,
            "TRIANGLE_BINDING": TRIANGLE_BINDING,
            "PLANE_BINDING": PLANE_BINDING,
            "VERTEX_BINDING": VERTEX_BINDING,
            "LIGHT_BINDING": LIGHT_BINDING,
            "REGION_BINDING": REGION_BINDING,
            "DISTANCE_UNIT": DISTANCE_UNIT,
            "TRIANGLE_UNIT": TRIANGLE_UNIT,
            "SHADOW_UNIT": SHADOW_UNIT,
            "LIGHT_DEPTH_UNIT": SHADOW_UNIT + max(self.prepared.lights.count, 1),
            "LIGHT_COUNT": max(self.prepared.lights.count, 1),
            "REGION_COUNT": len(self.regions),
            "KIND_NULL": NULL,
            "KIND_DIFFUSE": DIFFUSE,
            "KIND_MIRROR": MIRROR,
            "KIND_DIELECTRIC": DIELECTRIC,
            "LIGHT_POINT": LIGHT_POINT,
            "LIGHT_SPOT": LIGHT_SPOT,
            "LIGHT_DIRECTIONAL": LIGHT_DIRECTIONAL,
            "MAP_PERSPECTIVE": MAP_PERSPECTIVE,
            "MAP_CUBE": MAP_CUBE,
            "MAP_ORTHOGRAPHIC": MAP_ORTHOGRAPHIC,
            "REGION_BOX": REGION_BOX,
            "REGION_POLYTOPE": REGION_POLYTOPE,
        }

    def _upload_positions(self, eye: np.ndarray) -> None:
        """Eye-relative vertex positions: float64 subtraction, then float32."""
        eye = np.asarray(eye, float)
        if self._eye is not None and np.array_equal(eye, self._eye):
            return
        if self.visibility_vao is not None:
            self.visibility_vao.release()
        if self.positions is not None:
            self.positions.release()
        self.visibility_vao = self.positions = None
        if self.triangle_count:
            rel = np.ascontiguousarray((self.triangles - eye).reshape(-1, 3), np.float32)
            self.positions = self.ctx.buffer(rel.tobytes())
            self.visibility_vao = self.ctx.vertex_array(
                self.visibility_program, [(self.positions, "3f", "in_position")]
            )
        self._eye = eye.copy()

    def _light_records(self, eye: np.ndarray) -> np.ndarray:
        lights = self.prepared.lights
        rec = np.zeros(max(lights.count, 1), LIGHT_RECORD_DTYPE)
        n = lights.count
        rec["position"][:n] = lights.position - eye
        rec["kind"][:n] = lights.kind
        rec["direction"][:n] = lights.direction
        rec["cos_max"][:n] = lights.cos_max
        rec["intensity"][:n] = lights.intensity
        rec["aperture_radius"][:n] = lights.aperture_radius
        for i, smap in enumerate(self.shadow_maps):
            rec["map_right"][i], rec["map_up"][i], rec["map_back"][i] = smap.rotation
            rec["map_scale"][i] = smap.scale
            rec["texel_a"][i] = smap.texel_a
            rec["texel_b"][i] = smap.texel_b
            rec["map_mode"][i] = smap.mode
            rec["map_resolution"][i] = smap.resolution
        return rec

    def _region_records(self, eye: np.ndarray) -> np.ndarray:
        rec = np.zeros(max(len(self.regions), 1), REGION_RECORD_DTYPE)
        for i, (region, (first, count)) in enumerate(
            zip(self.regions, self._plane_ranges, strict=True)
        ):
            rec["lo"][i] = region.lo - eye
            rec["hi"][i] = region.hi - eye
            rec["kind"][i] = region.kind
            rec["radius"][i] = region.radius
            rec["sigma_t"][i] = region.sigma_t
            rec["plane_first"][i] = first
            rec["plane_count"][i] = count
        return rec

    def _set_pixel_rays(
        self, program: moderngl.Program, camera: PinholeCamera, jitter: tuple[float, float]
    ) -> None:
        # The same pixel rays as camera.pixel_directions (and passes/beams.glsl).
        for name, value in pixel_ray_uniforms(camera, jitter).items():
            _set(program, name, value)

    def execute(
        self,
        camera: PinholeCamera,
        jitter: tuple[float, float],
        camera_textures: CameraTextures,
        near: float,
        far: float,
    ) -> None:
        """Render `distance` and `radiance` for this pass's pixel rays (`draw_visibility`,
        then `shade`); camera_textures must hold this pass's camera optical-depth layers."""
        self.draw_visibility(camera, jitter, near, far)
        self.shade(camera, jitter, camera_textures)

    def draw_visibility(
        self, camera: PinholeCamera, jitter: tuple[float, float], near: float, far: float
    ) -> None:
        """Render `distance` (and the seen triangle) for this pass's pixel rays; near and far
        are the projection's clip planes [m]."""
        assert (camera.width, camera.height) == self.size, "the film size is fixed"
        eye = np.asarray(camera.position, float)
        self._upload_positions(eye)
        ctx = self.ctx

        # Visibility: depth-tested, two-sided, linear depth (see passes/surfaces.glsl).
        vis = self.visibility_program
        vis["u_camera_to_clip"].write(
            mat4_bytes(camera.world_to_clip_camera_relative(near, far, jitter))
        )
        depth_range = float(np.linalg.norm(self._geometry_corners - eye, axis=1).max())
        vis["u_depth_range"].value = depth_range * 1.01 + 1e-6 * max(self.prepared.extent, 1e-6)
        self._set_pixel_rays(vis, camera, jitter)
        self.visibility_fbo.use()
        self.visibility_fbo.clear(FAR, FAR, FAR, FAR, depth=1.0)
        ctx.disable(moderngl.CULL_FACE | moderngl.BLEND)
        ctx.enable(moderngl.DEPTH_TEST)
        ctx.depth_func = "<"
        if self.visibility_vao is not None:
            self.triangle_records.bind_to_storage_buffer(TRIANGLE_BINDING)
            self.visibility_vao.render(moderngl.TRIANGLES)
        ctx.disable(moderngl.DEPTH_TEST)

    def shade(
        self, camera: PinholeCamera, jitter: tuple[float, float], camera_textures: CameraTextures
    ) -> None:
        """Render `radiance` at the surfaces `draw_visibility` found this pass; camera_textures
        must hold this pass's camera optical-depth layers (with the same jitter)."""
        eye = np.asarray(camera.position, float)
        # Deferred shading of the seen diffuse surfaces.
        self.radiance_fbo.use()
        self.radiance_fbo.clear(0.0, 0.0, 0.0, 0.0)
        if not self.supported or self.triangle_count == 0:
            return
        shade = self.shade_program
        self._set_pixel_rays(shade, camera, jitter)
        _set(shade, "u_triangle_count", float(self.triangle_count))
        _set(shade, "u_ray_epsilon", float(self.prepared.ray_epsilon))
        _set(shade, "u_layers", camera_textures.layers)
        _set(shade, "u_camera_depth", CAMERA_DEPTH_UNIT)
        cube = _cube_basis()
        _write(shade, "u_cube_right", cube[:, 0])
        _write(shade, "u_cube_up", cube[:, 1])
        _write(shade, "u_cube_back", cube[:, 2])
        self.light_block.write(self._light_records(eye).tobytes())
        self.light_block.bind_to_uniform_block(LIGHT_BINDING)
        if self.regions:
            self.region_block.write(self._region_records(eye).tobytes())
            self.region_block.bind_to_uniform_block(REGION_BINDING)
            self.planes.bind_to_storage_buffer(PLANE_BINDING)
        self.triangle_records.bind_to_storage_buffer(TRIANGLE_BINDING)
        # The eye-relative corners, for the barycentric weights of the shading normal.
        assert self.positions is not None, "draw_visibility uploads them"
        self.positions.bind_to_storage_buffer(VERTEX_BINDING)
        self.distance.use(DISTANCE_UNIT)
        self.triangle_index.use(TRIANGLE_UNIT)
        camera_textures.bind_depth(CAMERA_DEPTH_UNIT)
        for i, smap in enumerate(self.shadow_maps):
            smap.texture.use(SHADOW_UNIT + i)
        if self.grid is not None:
            for name, value in self.grid.uniforms(eye).items():
                _set(shade, name, value)
            _set(shade, "u_grid_depth", GRID_DEPTH_UNIT)
            for name, value in self.grid.light_map_uniforms().items():
                _set(shade, name, value)
            self.grid.bind_camera_map(GRID_DEPTH_UNIT)
            self.grid.bind_light_maps(SHADOW_UNIT + max(self.prepared.lights.count, 1))
        self.shade_vao.render(moderngl.TRIANGLES, vertices=3)

    def read_distance(self) -> np.ndarray:
        """`distance` as (H, W) float32, row 0 at the top of the picture."""
        width, height = self.size
        data = np.frombuffer(self.distance.read(), np.float32).reshape(height, width)
        return to_gl_rows(data)

    def read_radiance(self) -> np.ndarray:
        """`radiance` as (H, W, 4) float32, row 0 at the top of the picture."""
        width, height = self.size
        data = np.frombuffer(self.radiance.read(), np.float32).reshape(height, width, 4)
        return to_gl_rows(data)

    def release(self) -> None:
        self.ctx.detect_framebuffer(0).use()  # never release the bound framebuffer
        for smap in self.shadow_maps:
            smap.release()
        self.shadow_maps = ()
        for obj in (
            self.visibility_vao,
            self.positions,
            self.shade_vao,
            self.visibility_fbo,
            self.radiance_fbo,
            self._depth,
            self.distance,
            self.triangle_index,
            self.radiance,
            self.triangle_records,
            self.planes,
            self.light_block,
            self.region_block,
        ):
            if obj is not None:
                obj.release()
        self.visibility_vao = self.positions = None
