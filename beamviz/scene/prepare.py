"""`prepare()`: the only place render-time values are derived from the authored scene.

It computes σt and albedo per medium, tessellates every shape, turns medium boxes into
invisible boundary surfaces, decides which medium lies on each side of every triangle, and
builds the ray engine. The shooter, the CPU reference and the GPU all read `PreparedScene`.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from beamviz.raycast import MISS, RayEngine
from beamviz.scene import geometry
from beamviz.scene import model as m
from beamviz.scene.camera import PinholeCamera
from beamviz.scene.density import noise_grid, trilinear
from beamviz.scene.load import load_density

VACUUM = -1

# Material codes shared with the GPU (passed to GLSL as defines).
NULL, DIFFUSE, MIRROR, DIELECTRIC = 0, 1, 2, 3
LIGHT_POINT, LIGHT_SPOT, LIGHT_DIRECTIONAL = 0, 1, 2

# Default pass-1 surface photon radius as a fraction of the scene's extent (the diagonal of
# its bounds). UPBP's scripts use 0.0015 at 800² with millions of photons per iteration;
# beamviz's scenes trace 10⁴ paths per pass, so the default is wider (docs/scene-format.md).
SURFACE_RADIUS_FRACTION = 0.01

# A fixed, irrational-looking direction for inside/outside queries, so it is unlikely to
# graze an edge of axis-aligned geometry.
_PROBE_DIR = np.array([0.5773502691896258, 0.5831237718815221, 0.5714910599372694])
_PROBE_DIR = _PROBE_DIR / np.linalg.norm(_PROBE_DIR)


@dataclass(frozen=True)
class MediaTable:
    """Per-medium render values, indexed by medium id (VACUUM = -1 is no medium).

    sigma_a, sigma_s, sigma_t : (M, 3) float64, 1/m.
    g : (M,) float64, HG asymmetry.
    grey : (M,) bool, σt equal in all channels (free flight needs no spectral weighting).
    scatters : (M,) bool, σs > 0 in some channel (only these media get beams).
    names : medium names, in scene order.
    heterogeneous : (M,) bool, grid media: their σ above are scales of the density.
    grids : per medium, the (nx, ny, nz) float32 density grid (None for homogeneous media).
    grid_min, grid_max : (M, 3) world box of each grid (zeros for homogeneous media).
    majorant : (M,) max σt inside each medium (σt · max density for grids), 1/m.
    bound_min, bound_max : (M, 3) a world box holding all of each medium: its box, or the
        bounding box of the shapes it fills. A light path past it has left the medium
        through a crack in the geometry, whatever its medium id says (shoot/shooter.py).
    """

    sigma_a: np.ndarray
    sigma_s: np.ndarray
    sigma_t: np.ndarray
    g: np.ndarray
    grey: np.ndarray
    scatters: np.ndarray
    names: tuple[str, ...]
    heterogeneous: np.ndarray
    grids: tuple[np.ndarray | None, ...]
    grid_min: np.ndarray
    grid_max: np.ndarray
    majorant: np.ndarray
    bound_min: np.ndarray
    bound_max: np.ndarray

    @property
    def count(self) -> int:
        return len(self.names)

    @property
    def sigma_t_uniform(self) -> np.ndarray:
        """σt (M, 3) of the homogeneous media, zero rows for grid media: the part of the
        optical depth that is exact per interval (grids are ray marched)."""
        return np.where(self.heterogeneous[:, None], 0.0, self.sigma_t)

    @functools.cached_property
    def grid_voxels(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Every grid's density in one flat float32 array (C order), each medium's offset
        into it (M,) and its shape (M, 3) (zeros for homogeneous media): the form the
        compiled delta tracking reads."""
        offsets = np.zeros(len(self.grids), np.int64)
        shapes = np.zeros((len(self.grids), 3), np.int64)
        parts, size = [], 0
        for medium, grid in enumerate(self.grids):
            if grid is not None:
                offsets[medium], shapes[medium] = size, grid.shape
                parts.append(np.ascontiguousarray(grid, np.float32).ravel())
                size += grid.size
        voxels = np.concatenate(parts) if parts else np.zeros(0, np.float32)
        return voxels, offsets, shapes

    def grid_density(self, medium: np.ndarray, points: np.ndarray) -> np.ndarray:
        """Density (N,) at points (N, 3) of the grid media `medium` (N,), one id per point."""
        out = np.zeros(len(points))
        for index in np.unique(medium):
            sel = medium == index
            out[sel] = self.density(int(index), points[sel])
        return out

    def density(self, medium: int, points: np.ndarray) -> np.ndarray:
        """Density (N,) of grid medium `medium` at world points (N, 3)."""
        grid = self.grids[medium]
        assert grid is not None, f"medium {medium} is homogeneous"
        return trilinear(grid, self.grid_min[medium], self.grid_max[medium], points)


@dataclass(frozen=True)
class SurfaceTable:
    """Per-surface values (the scene's shapes, then one invisible box per boxed medium).

    kind : (S,) int, NULL / DIFFUSE / MIRROR / DIELECTRIC.
    albedo : (S, 3) float64 (diffuse only).
    ior : (S,) float64, inside over outside (dielectric only).
    front_medium, back_medium : (S,) int, medium on the side the normal points to, and behind.
        Where medium boxes touch, the medium past a box face is found per point
        (`PreparedScene.medium_across`).
    labels : e.g. "shape[2]" or "medium[0].box", for messages and counters.
    box_of : (S,) int, the medium whose box the surface is (VACUUM for shapes).
    """

    kind: np.ndarray
    albedo: np.ndarray
    ior: np.ndarray
    front_medium: np.ndarray
    back_medium: np.ndarray
    labels: tuple[str, ...]
    box_of: np.ndarray


@dataclass(frozen=True)
class LightTable:
    """Per-light emission values.

    kind : (L,) int, LIGHT_POINT / LIGHT_SPOT / LIGHT_DIRECTIONAL.
    position : (L, 3) point/spot position, or the aperture centre of a directional light.
    direction : (L, 3) unit spot axis / directional travel direction (zero for points).
    cos_max : (L,) cosine of the spot half-angle (-1 for point lights).
    aperture_radius : (L,) directional lights only.
    power : (L, 3) emitted flux per channel, W.
    intensity : (L, 3) W/sr for point/spot lights; irradiance W/m² for directional lights.
    medium : (L,) medium id at the light position (aperture centre for directional).
    """

    kind: np.ndarray
    position: np.ndarray
    direction: np.ndarray
    cos_max: np.ndarray
    aperture_radius: np.ndarray
    power: np.ndarray
    intensity: np.ndarray
    medium: np.ndarray

    @property
    def count(self) -> int:
        return len(self.kind)


@dataclass(frozen=True)
class PreparedScene:
    """Everything the renderer needs, derived once from a `Scene`."""

    scene: m.Scene
    camera: PinholeCamera
    media: MediaTable
    surfaces: SurfaceTable
    lights: LightTable
    triangles: np.ndarray  # (T, 3, 3) float64 corners
    triangle_normal: np.ndarray  # (T, 3) unit geometric normal (points to the front side)
    vertex_normal: np.ndarray  # (T, 3, 3) unit shading normal at each corner, front side
    triangle_surface: np.ndarray  # (T,) surface index
    bounds: tuple[np.ndarray, np.ndarray]  # world AABB of geometry, lights and camera
    ray_epsilon: float  # offset for rays leaving a surface, m
    camera_medium: int
    engine: RayEngine

    @property
    def settings(self) -> m.RenderSettings:
        return self.scene.render

    @property
    def extent(self) -> float:
        return float(np.linalg.norm(self.bounds[1] - self.bounds[0]))

    @property
    def surface_radius(self) -> float:
        """Pass-1 radius of the surface photons' kernel, m: the authored one, else
        SURFACE_RADIUS_FRACTION × the extent (the diagonal of the scene's bounds)."""
        r = self.settings.surface_radius
        return float(r) if r is not None else SURFACE_RADIUS_FRACTION * (self.extent or 1.0)

    def shading_normal(self, triangle: np.ndarray, points: np.ndarray) -> np.ndarray:
        """Unit shading normals (N, 3) at `points` (N, 3) on triangles `triangle` (N,): the
        corner normals interpolated there (`geometry.interpolate_normals`), on the side the
        geometric normal points to."""
        return geometry.interpolate_normals(self.triangles[triangle],
                                            self.vertex_normal[triangle],
                                            self.triangle_normal[triangle], points)

    def medium_at(self, points: np.ndarray) -> np.ndarray:
        """Medium id (N,) at each point (N, 3): the side of the first surface hit along a
        fixed probe direction tells which medium encloses the point (through a medium box's
        face, the box holding the point, so touching boxes are told apart)."""
        points = np.atleast_2d(np.asarray(points, float))
        dirs = np.broadcast_to(_PROBE_DIR, points.shape)
        _, tri = self.engine.intersect(points, dirs)
        out = np.full(len(points), VACUUM, dtype=np.int64)
        hit = tri != MISS
        surf = self.triangle_surface[tri[hit]]
        facing_back = self.triangle_normal[tri[hit]] @ _PROBE_DIR > 0
        out[hit] = self.medium_across(surf, ~facing_back, points[hit])
        return out

    def medium_across(self, surface: np.ndarray, to_front: np.ndarray,
                      points: np.ndarray) -> np.ndarray:
        """Medium id (N,) on the far side of crossed `surface`s (N,), travelling `to_front`
        (N,) (towards the side the normal points to), at `points` (N, 3) just past them.

        A shape's sides hold one medium each. A medium box's face can separate different
        media at different places (a box of smoke standing on a box of haze: the haze's
        top has smoke above it in one part and air elsewhere), so past a box face the
        medium is that of the box holding the point; outside every box it is the face's
        own side medium."""
        side = np.where(to_front, self.surfaces.front_medium[surface],
                        self.surfaces.back_medium[surface])
        box_face = self.surfaces.box_of[surface] != VACUUM
        if box_face.any():
            inner = self.box_medium_at(points[box_face])
            side[box_face] = np.where(inner != VACUUM, inner, side[box_face])
        return side

    def box_medium_at(self, points: np.ndarray) -> np.ndarray:
        """The medium whose box strictly holds each point (N, 3), or VACUUM (boxes may touch
        but never overlap: the loader refuses that)."""
        out = np.full(len(points), VACUUM, dtype=np.int64)
        for i, md in enumerate(self.scene.media):
            if md.box is not None:
                inside = np.all((points > np.asarray(md.box.min, float))
                                & (points < np.asarray(md.box.max, float)), axis=1)
                out[inside] = i
        return out


def _density_grid(scene: m.Scene, index: int, medium: m.GridMedium) -> np.ndarray:
    if medium.file is not None:
        return load_density(Path(scene.base_dir) / medium.file, scene.source,
                            f"medium[{index}].file")
    assert medium.noise is not None
    return noise_grid(medium.noise)


def _media_table(scene: m.Scene) -> MediaTable:
    sa = np.array([md.sigma_a for md in scene.media], float).reshape(-1, 3)
    ss = np.array([md.sigma_s for md in scene.media], float).reshape(-1, 3)
    st = sa + ss
    grids = tuple(_density_grid(scene, i, md) if isinstance(md, m.GridMedium) else None
                  for i, md in enumerate(scene.media))
    box_min = np.array([md.box.min if isinstance(md, m.GridMedium) else (0, 0, 0)
                        for md in scene.media], float).reshape(-1, 3)
    box_max = np.array([md.box.max if isinstance(md, m.GridMedium) else (0, 0, 0)
                        for md in scene.media], float).reshape(-1, 3)
    peak = np.array([float(g.max()) if g is not None and g.size else 1.0 for g in grids])
    return MediaTable(
        sigma_a=sa, sigma_s=ss, sigma_t=st,
        g=np.array([md.g for md in scene.media], float),
        grey=np.all(st == st[:, :1], axis=1) if len(st) else np.zeros(0, bool),
        scatters=np.any(ss > 0, axis=1),
        names=tuple(md.name for md in scene.media),
        heterogeneous=np.array([g is not None for g in grids], bool),
        grids=grids, grid_min=box_min, grid_max=box_max,
        majorant=(st.max(axis=1) if len(st) else np.zeros(0)) * peak,
        bound_min=np.array([md.box.min if md.box is not None else (np.inf,) * 3
                            for md in scene.media], float).reshape(-1, 3),
        bound_max=np.array([md.box.max if md.box is not None else (-np.inf,) * 3
                            for md in scene.media], float).reshape(-1, 3),
    )


def _shape_bounds(media: MediaTable, surfaces: SurfaceTable, triangles: np.ndarray,
                  tri_surface: np.ndarray) -> MediaTable:
    """`media` with the bounds of each shape-filled medium: the box around the triangles
    of the shapes it fills (box media keep their box)."""
    lo, hi = media.bound_min.copy(), media.bound_max.copy()
    for i in range(media.count):
        fills = (surfaces.back_medium == i) & (surfaces.box_of == VACUUM)
        corners = triangles[fills[tri_surface]].reshape(-1, 3) if len(triangles) else None
        if corners is not None and len(corners):
            lo[i] = np.minimum(lo[i], corners.min(axis=0))
            hi[i] = np.maximum(hi[i], corners.max(axis=0))
    return replace(media, bound_min=lo, bound_max=hi)


def _containing_box_medium(scene: m.Scene, point: np.ndarray) -> int:
    for i, md in enumerate(scene.media):
        if md.box is not None and np.all(point > md.box.min) and np.all(point < md.box.max):
            return i
    return VACUUM


def _light_table(scene: m.Scene) -> LightTable:
    rows = []
    for light in scene.lights:
        power = np.asarray(
            light.irradiance if isinstance(light, m.DirectionalLight) else light.power, float)
        if isinstance(light, m.PointLight):
            rows.append((LIGHT_POINT, light.position, (0, 0, 0), -1.0, 0.0, power,
                         power / (4 * np.pi)))
        elif isinstance(light, m.SpotLight):
            cos_max = np.cos(np.radians(light.cone_angle))
            d = np.asarray(light.direction, float)
            rows.append((LIGHT_SPOT, light.position, d / np.linalg.norm(d), cos_max, 0.0, power,
                         power / (2 * np.pi * (1 - cos_max))))
        else:
            d = np.asarray(light.direction, float)
            area = np.pi * light.aperture_radius**2
            rows.append((LIGHT_DIRECTIONAL, light.aperture_center, d / np.linalg.norm(d), 1.0,
                         light.aperture_radius, power * area, power))
    col = list(zip(*rows, strict=True))
    return LightTable(
        kind=np.array(col[0], int), position=np.array(col[1], float),
        direction=np.array(col[2], float), cos_max=np.array(col[3], float),
        aperture_radius=np.array(col[4], float), power=np.array(col[5], float),
        intensity=np.array(col[6], float), medium=np.full(len(rows), VACUUM, int),
    )


_KIND = {m.NullMaterial: NULL, m.Diffuse: DIFFUSE, m.Mirror: MIRROR, m.Dielectric: DIELECTRIC}


def prepare(scene: m.Scene, *, reuse: PreparedScene | None = None) -> PreparedScene:
    """Derive every render-time value from `scene` (see the module docstring).

    With `reuse` (a scene prepared before) whose world is `scene`'s (`same_world`: only the
    camera, the film or the render settings changed, as on a viewer camera move), its
    tables and ray engine are kept and only the view-dependent values are made again; the
    result equals a fresh `prepare(scene)`.
    """
    if reuse is not None and same_world(reuse.scene, scene):
        return _place_view(reuse, scene)
    media = _media_table(scene)
    names = {name: i for i, name in enumerate(media.names)}
    base_dir = Path(scene.base_dir)

    tri_chunks, normal_chunks, surface_rows = [], [], []
    for i, shape in enumerate(scene.shapes):
        tris, corner_normals = geometry.triangulate(shape, base_dir, source=scene.source,
                                                    key=f"shape[{i}]")
        centre = 0.5 * (tris.reshape(-1, 3).min(0) + tris.reshape(-1, 3).max(0))
        outside = _containing_box_medium(scene, centre)
        # Sphere and box solids are closed; a mesh is closed only if watertight. An open
        # surface has the same medium on both sides.
        if isinstance(shape.geometry, m.MeshShape):
            closed = geometry.is_closed(tris)
        else:
            closed = not isinstance(shape.geometry, m.Quad)
        if shape.interior is not None:
            inside = names[shape.interior]
        else:
            inside = VACUUM if closed else outside
        mat = shape.material
        albedo = mat.albedo if isinstance(mat, m.Diffuse) else (0.0, 0.0, 0.0)
        ior = mat.ior if isinstance(mat, m.Dielectric) else 1.0
        surface_rows.append((_KIND[type(mat)], albedo, ior, outside, inside, f"shape[{i}]",
                             VACUUM))
        tri_chunks.append(tris)
        normal_chunks.append(corner_normals)
    for i, md in enumerate(scene.media):
        if md.box is not None:
            box = geometry.box_triangles(md.box.min, md.box.max)
            tri_chunks.append(box.triangles)
            normal_chunks.append(box.normals)
            surface_rows.append((NULL, (0.0, 0.0, 0.0), 1.0, VACUUM, i, f"medium[{i}].box", i))

    triangles = np.concatenate(tri_chunks) if tri_chunks else np.zeros((0, 3, 3))
    tri_surface = np.concatenate(
        [np.full(len(c), s) for s, c in enumerate(tri_chunks)]) if tri_chunks else np.zeros(0, int)
    corner_normals = np.concatenate(normal_chunks) if normal_chunks else np.zeros((0, 3, 3))
    normals, area = geometry.triangle_normals(triangles)
    keep = area > 0  # degenerate triangles cannot be hit and have no normal
    triangles, normals, tri_surface = triangles[keep], normals[keep], tri_surface[keep]
    corner_normals = corner_normals[keep]

    col = list(zip(*surface_rows, strict=True)) if surface_rows else [[]] * 7
    surfaces = SurfaceTable(
        kind=np.array(col[0], int), albedo=np.array(col[1], float).reshape(-1, 3),
        ior=np.array(col[2], float), front_medium=np.array(col[3], int),
        back_medium=np.array(col[4], int), labels=tuple(col[5]),
        box_of=np.array(col[6], int),
    )
    media = _shape_bounds(media, surfaces, triangles, tri_surface)
    world = PreparedScene(
        scene=scene, camera=PinholeCamera.from_scene(scene.camera, scene.film), media=media,
        surfaces=surfaces, lights=_light_table(scene), triangles=triangles,
        triangle_normal=normals, vertex_normal=corner_normals, triangle_surface=tri_surface,
        bounds=(np.zeros(3),) * 2,
        ray_epsilon=0.0, camera_medium=VACUUM, engine=RayEngine(triangles),
    )
    return _place_view(world, scene)


def same_world(a: m.Scene, b: m.Scene) -> bool:
    """Whether two scenes differ at most in the camera, the film and the render settings:
    what `prepare(b, reuse=prepare(a))` may keep (the ray engine and every table)."""
    return replace(a, camera=b.camera, film=b.film, render=b.render) == b


def _place_view(world: PreparedScene, scene: m.Scene) -> PreparedScene:
    """`world` (its tables and ray engine) seen from `scene`'s camera: the camera, the
    bounds of geometry, lights and camera, the ray epsilon they scale, and the media at the
    lights and at the camera."""
    camera = PinholeCamera.from_scene(scene.camera, scene.film)
    points = [camera.position[None], world.lights.position]
    if len(world.triangles):
        points.append(world.triangles.reshape(-1, 3))
    allpts = np.concatenate(points)
    lo, hi = allpts.min(0), allpts.max(0)
    extent = float(np.linalg.norm(hi - lo)) or 1.0
    prepared = replace(world, scene=scene, camera=camera, bounds=(lo, hi),
                       ray_epsilon=1e-5 * extent, camera_medium=VACUUM)
    lights = replace(prepared.lights, medium=prepared.medium_at(prepared.lights.position))
    prepared = replace(prepared, lights=lights)
    cam_medium = int(prepared.medium_at(camera.position[None])[0])
    return replace(prepared, camera_medium=cam_medium)
