"""Tests of beamviz.gpu.passes.surfaces (SurfacePass) against the CPU reference.

Each scene is rendered by the pass and by `trace_camera` (beamviz/render_cpu.py, float64
with Embree's float32 hits) with the same jittered pixel rays, then compared:

- distance: relative error < 1e-4 where both see a surface, away from silhouettes (a pixel
  whose CPU distance differs by > 5 % from a 4-neighbour's, or whose neighbour sees none);
- radiance: >= 98 % of the lit pixels within 1e-3 relative, and the mean over the pixels
  that are not at a shadow or silhouette edge within 1e-3 relative. A shadow edge is a pixel
  whose CPU "lit by light l" flag differs from a 4-neighbour's for some light (the shadow
  map quantises the outline of a shadow to its texels; the bias misses contact shadows).

The tolerances are float32's: the pass computes every term exactly as the CPU does (the
tessellated sphere included), so away from edges the only differences are rounding; the
tests also hold every such pixel, not only their mean, to 1e-3 (measured: <= 3e-5).

Scenes: (a) the bundled spotlight_fog, (b) a point light, a box occluder and a fog box,
(b') the same under a spot wide enough for a cube map, (c) a directional light with an
aperture through a sphere of smoke, with a mirror and a glass block casting shadows, (d) a
quad seen from its back. Every shape lies wholly inside or outside each medium box: the CPU
(beamviz/scene/prepare.py) gives a whole surface the medium at its centre, so a surface that
straddles a box boundary is shaded there as if it were all inside, which the pass, tracing
the boundary itself, does not reproduce.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import dataclasses
import tracemalloc
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import moderngl
import numpy as np
import pytest

from beamviz.camera_trace import CameraFrame, trace_camera
from beamviz.estimators.surface_direct import direct_radiance
from beamviz.gpu.context import expect_gpu
from beamviz.gpu.layouts import (
    LIGHT_RECORD_DTYPE,
    MAP_CUBE,
    MAP_ORTHOGRAPHIC,
    MAP_PERSPECTIVE,
    PLANE_DTYPE,
    REGION_BOX,
    REGION_POLYTOPE,
    REGION_RECORD_DTYPE,
    TRIANGLE_RECORD_DTYPE,
)
from beamviz.gpu.medium_regions import _polytope, medium_regions
from beamviz.gpu.passes.surfaces import SurfacePass
from beamviz.gpu.shaders import ShaderLibrary
from beamviz.gpu.shadow_maps import (
    CUBE_ATLAS,
    FOOTPRINT_RAYS,
    SHADOW_MAX_RESOLUTION,
    SHADOW_MIN_RESOLUTION,
    TEXELS_PER_PIXEL,
    shadow_map_resolution,
)
from beamviz.gpu.targets import CameraTextures
from beamviz.raycast import RayEngine
from beamviz.resources import data_folder
from beamviz.scene.camera import PinholeCamera
from beamviz.scene.load import load_scene, scene_from_dict
from beamviz.scene.model import Camera, Film, Scene, SpotLight
from beamviz.scene.prepare import PreparedScene, prepare
from beamviz.tracing import FAR

WIDTH, HEIGHT = 96, 64
JITTER = (0.23, -0.31)
DISTANCE_RTOL = 1e-4
RADIANCE_RTOL = 1e-3
LIT_FRACTION = 0.98
SILHOUETTE_JUMP = 0.05


@pytest.fixture(scope="module")
def shaders() -> ShaderLibrary:
    return ShaderLibrary()


# ------------------------------------------------------------------------------------------
# Scenes


def _film() -> dict[str, int]:
    return {"width": WIDTH, "height": HEIGHT}


def spotlight_fog() -> Scene:
    scene = load_scene(data_folder("scenes") / "spotlight_fog.toml")
    return dataclasses.replace(scene, film=Film(WIDTH, HEIGHT))


def point_box_fog() -> Scene:
    """A point light over a diffuse floor, a diffuse box casting a shadow, a wall behind, and
    a box of fog holding the floor and the box; the light (above the fog) and the wall are
    outside it, so light legs both enter and leave the fog. (Each shape lies wholly inside
    or outside the fog: the CPU gives a whole shape the medium at its centre.)"""
    return scene_from_dict(
        {
            "film": _film(),
            "camera": {"position": [0.4, 1.6, 4.2], "look_at": [0.0, 0.4, 0.0], "fov": 55},
            "light": [{"type": "point", "position": [0.3, 1.3, -0.8], "power": [40.0, 36.0, 30.0]}],
            "medium": [
                {
                    "name": "fog",
                    "type": "homogeneous",
                    "sigma_a": [0.05, 0.1, 0.15],
                    "sigma_s": [0.3, 0.3, 0.3],
                    "box": {"min": [-3.0, -0.1, -2.0], "max": [3.0, 0.9, 3.0]},
                }
            ],
            "shape": [
                {
                    "type": "quad",
                    "center": [0.0, 0.0, 0.5],
                    "normal": [0.0, 1.0, 0.0],
                    "size": [6.0, 5.0],
                    "material": {"type": "diffuse", "albedo": [0.7, 0.6, 0.5]},
                },
                {
                    "type": "quad",
                    "center": [0.0, 1.5, -2.2],
                    "normal": [0.0, 0.0, 1.0],
                    "size": [6.0, 3.0],
                    "material": {"type": "diffuse", "albedo": [0.5, 0.6, 0.7]},
                },
                {
                    "type": "box",
                    "min": [-0.6, 0.0, -0.4],
                    "max": [-0.1, 0.7, 0.1],
                    "material": {"type": "diffuse", "albedo": [0.8, 0.8, 0.8]},
                },
            ],
        }
    )


def directional_sphere_medium() -> Scene:
    """A directional light through an aperture, across a sphere of coloured smoke (a NULL
    boundary: invisible, but it attenuates the light legs) onto a floor, with a mirror and a
    glass block in the beam: both cast shadows (any non-NULL surface stops a shadow ray)."""
    return scene_from_dict(
        {
            "film": _film(),
            "camera": {"position": [0.3, 2.4, 2.6], "look_at": [0.2, 0.0, 0.1], "fov": 50},
            "light": [
                {
                    "type": "directional",
                    "direction": [0.7, -1.0, 0.3],
                    "irradiance": [3.0, 3.0, 3.0],
                    "aperture": {"center": [-1.6, 3.0, -0.8], "radius": 1.3},
                }
            ],
            "medium": [
                {
                    "name": "smoke",
                    "type": "homogeneous",
                    "sigma_a": [0.3, 0.6, 0.9],
                    "sigma_s": [0.4, 0.4, 0.4],
                }
            ],
            "shape": [
                {
                    "type": "quad",
                    "center": [0.0, 0.0, 0.0],
                    "normal": [0.0, 1.0, 0.0],
                    "size": [5.0, 5.0],
                    "material": {"type": "diffuse", "albedo": [0.8, 0.8, 0.8]},
                },
                {
                    "type": "sphere",
                    "center": [-0.3, 1.3, -0.2],
                    "radius": 0.8,
                    "material": {"type": "null"},
                    "interior": "smoke",
                },
                {
                    "type": "quad",
                    "center": [1.1, 0.45, -0.6],
                    "normal": [-1.0, 0.0, 0.3],
                    "size": [0.8, 0.9],
                    "material": {"type": "mirror"},
                },
                {
                    "type": "box",
                    "min": [0.3, 0.0, 0.6],
                    "max": [0.6, 0.35, 0.9],
                    "material": {"type": "dielectric", "ior": 1.5},
                },
            ],
        }
    )


def quad_back_side() -> Scene:
    """A quad whose normal faces away from the camera, lit on the camera's side by a spot
    (the shading normal must turn toward the viewer) and from behind by a point light
    (which must not light the seen side)."""
    return scene_from_dict(
        {
            "film": _film(),
            "camera": {"position": [0.3, 0.2, 3.0], "look_at": [0.0, 0.0, 0.0], "fov": 45},
            "light": [
                {
                    "type": "spot",
                    "position": [0.6, 0.8, 1.5],
                    "direction": [-0.4, -0.5, -1.0],
                    "cone_angle": 35,
                    "power": [20.0, 20.0, 20.0],
                },
                {"type": "point", "position": [0.0, 0.0, -1.0], "power": [50.0, 50.0, 50.0]},
            ],
            "medium": [
                {
                    "name": "haze",
                    "type": "homogeneous",
                    "sigma_a": [0.1, 0.1, 0.1],
                    "sigma_s": [0.1, 0.2, 0.3],
                    "box": {"min": [-3.0, -3.0, 0.5], "max": [3.0, 3.0, 2.0]},
                }
            ],
            "shape": [
                {
                    "type": "quad",
                    "center": [0.0, 0.0, 0.0],
                    "normal": [0.0, 0.0, -1.0],
                    "size": [2.0, 1.5],
                    "material": {"type": "diffuse", "albedo": [0.9, 0.5, 0.3]},
                },
            ],
        }
    )


def wide_spot_box_fog() -> Scene:
    """point_box_fog lit by a spot wider than SPOT_CUBE_ANGLE: its map is a cube."""
    scene = point_box_fog()
    spot = SpotLight(
        position=(0.3, 1.3, -0.8),
        direction=(0.2, -1.0, 0.3),
        cone_angle=75.0,
        power=(40.0, 36.0, 30.0),
    )
    return dataclasses.replace(scene, lights=(spot,))


SCENES = {
    "spotlight_fog": spotlight_fog,
    "point_box_fog": point_box_fog,
    "directional_sphere_medium": directional_sphere_medium,
    "quad_back_side": quad_back_side,
    "wide_spot_box_fog": wide_spot_box_fog,
}

# What each scene must exercise: (shadow map layout per light, region kinds, at least this
# many shadowed pixels: inside a light's reach and facing it, but blocked).
EXPECTED = {
    "spotlight_fog": ((MAP_PERSPECTIVE,), (REGION_BOX,), 30),
    "point_box_fog": ((MAP_CUBE,), (REGION_BOX,), 100),
    "directional_sphere_medium": ((MAP_ORTHOGRAPHIC,), (REGION_POLYTOPE,), 50),
    "quad_back_side": ((MAP_PERSPECTIVE, MAP_CUBE), (REGION_BOX,), 0),
    "wide_spot_box_fog": ((MAP_CUBE,), (REGION_BOX,), 100),
}


# ------------------------------------------------------------------------------------------
# Rendering both ways


@dataclasses.dataclass
class Comparison:
    name: str
    prepared: PreparedScene
    frame: CameraFrame
    gpu_distance: np.ndarray  # (H, W)
    gpu_radiance: np.ndarray  # (H, W, 4)
    shadow_modes: tuple[int, ...]
    region_kinds: tuple[int, ...]
    shadow_resolutions: tuple[int, ...] = ()

    @property
    def cpu_distance(self) -> np.ndarray:
        cam = self.prepared.camera
        return self.frame.walk.end_t.reshape(cam.height, cam.width)

    @property
    def cpu_radiance(self) -> np.ndarray:
        cam = self.prepared.camera
        return self.frame.surface.reshape(cam.height, cam.width, 3)


def render_both(
    ctx: moderngl.Context, shaders: ShaderLibrary, name: str, film: Film | None = None
) -> Comparison:
    """Render scene `name` by the pass and by the CPU, on its film or on `film`."""
    scene = SCENES[name]()
    if film is not None:
        scene = dataclasses.replace(scene, film=film)
    prepared = prepare(scene)
    frame = trace_camera(prepared, JITTER)
    camera_textures = CameraTextures(ctx, prepared.camera.width, prepared.camera.height)
    surface_pass = SurfacePass(ctx, shaders, prepared)
    try:
        assert surface_pass.supported, surface_pass.unsupported_reason
        camera_textures.upload(frame.walk, prepared.media.sigma_t)
        extent = prepared.extent
        surface_pass.execute(prepared.camera, JITTER, camera_textures, 1e-4 * extent, 1e4 * extent)
        distance = surface_pass.read_distance().copy()
        radiance = surface_pass.read_radiance().copy()
        modes = tuple(s.mode for s in surface_pass.shadow_maps)
        kinds = tuple(r.kind for r in surface_pass.regions)
        resolutions = tuple(s.resolution for s in surface_pass.shadow_maps)
    finally:
        ctx.detect_framebuffer(0).use()
        surface_pass.release()
        camera_textures.release()
    return Comparison(name, prepared, frame, distance, radiance, modes, kinds, resolutions)


def _neighbours_differ(mask_or_values: np.ndarray, differ) -> np.ndarray:
    """(H, W) bool: some 4-neighbour differs from the pixel by `differ(a, b)`."""
    out = np.zeros(mask_or_values.shape[:2], bool)
    a = mask_or_values
    for axis in (0, 1):
        n = a.shape[axis]
        lo = [slice(None)] * a.ndim
        hi = [slice(None)] * a.ndim
        lo[axis], hi[axis] = slice(0, n - 1), slice(1, n)
        d = differ(a[tuple(lo)], a[tuple(hi)])
        if d.ndim > 2:
            d = d.any(axis=tuple(range(2, d.ndim)))
        olo = [slice(None)] * 2
        ohi = [slice(None)] * 2
        olo[axis], ohi[axis] = slice(0, n - 1), slice(1, n)
        out[tuple(olo)] |= d
        out[tuple(ohi)] |= d
    return out


def silhouette_pixels(cpu_distance: np.ndarray) -> np.ndarray:
    def jump(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        fa, fb = np.isfinite(a), np.isfinite(b)
        both = fa & fb
        rel = np.zeros(a.shape)
        rel[both] = np.abs(a[both] - b[both]) / np.minimum(a[both], b[both])
        return (fa != fb) | (rel > SILHOUETTE_JUMP)

    return _neighbours_differ(cpu_distance, jump)


def lit_by_light(
    prepared: PreparedScene, frame: CameraFrame, *, shadows: bool = True
) -> np.ndarray:
    """(H, W, L) bool: the CPU's direct light from light l reaches the pixel's surface
    (with shadows=False: would reach it if nothing blocked the shadow rays)."""
    if not shadows:
        prepared = dataclasses.replace(prepared, engine=RayEngine(np.zeros((0, 3, 3))))
    cam = prepared.camera
    w = frame.walk
    end = np.where(np.isfinite(w.end_t), w.end_t, 0.0)
    points = cam.position + frame.directions * end[:, None]
    masks = []
    for li in range(prepared.lights.count):
        one = dataclasses.replace(
            prepared.lights,
            **{
                f.name: getattr(prepared.lights, f.name)[li : li + 1]
                for f in dataclasses.fields(prepared.lights)
            },
        )
        single = dataclasses.replace(prepared, lights=one)
        radiance = direct_radiance(single, points, w.end_triangle, frame.directions)
        masks.append(radiance.max(axis=1) > 0)
    return np.stack(masks, axis=1).reshape(cam.height, cam.width, -1)


@dataclasses.dataclass
class Metrics:
    distance_max_rel: float
    hit_mismatch: int
    lit: int
    lit_within: float
    interior_max_rel: float
    interior_mean_rel: float
    edge_pixels: int


def measure(c: Comparison) -> Metrics:
    cpu_d, gpu_d = c.cpu_distance, c.gpu_distance
    silhouette = silhouette_pixels(cpu_d)
    cpu_hit = np.isfinite(cpu_d)
    gpu_hit = gpu_d < 0.5 * FAR
    # Where the GPU sees nothing it must hold FAR exactly (the beam pass reads it).
    assert np.all(gpu_d[~gpu_hit] == np.float32(FAR))
    mismatch = int(np.sum((cpu_hit != gpu_hit) & ~silhouette))
    both = cpu_hit & gpu_hit & ~silhouette
    distance_rel = np.abs(gpu_d[both] - cpu_d[both]) / cpu_d[both]

    cpu_r = c.cpu_radiance
    gpu_r = c.gpu_radiance[..., :3].astype(np.float64)
    shadow_edge = _neighbours_differ(lit_by_light(c.prepared, c.frame), np.not_equal)
    edge = silhouette | shadow_edge
    lit = (cpu_r.max(axis=2) > 0) | (gpu_r.max(axis=2) > 0)
    scale = np.maximum(cpu_r.max(axis=2), 1e-30)
    rel = np.abs(gpu_r - cpu_r).max(axis=2) / scale
    interior = ~edge
    cpu_mean = cpu_r[interior].mean(axis=0)
    gpu_mean = gpu_r[interior].mean(axis=0)
    mean_rel = float(np.max(np.abs(gpu_mean - cpu_mean) / np.maximum(cpu_mean, 1e-30)))
    interior_lit = interior & lit
    return Metrics(
        distance_max_rel=float(distance_rel.max()) if distance_rel.size else 0.0,
        hit_mismatch=mismatch,
        lit=int(lit.sum()),
        lit_within=float(np.mean(rel[lit] < RADIANCE_RTOL)) if lit.any() else 1.0,
        interior_max_rel=float(rel[interior_lit].max()) if interior_lit.any() else 0.0,
        interior_mean_rel=mean_rel,
        edge_pixels=int(edge.sum()),
    )


# ------------------------------------------------------------------------------------------
# Comparisons with the CPU reference


@pytest.fixture(scope="module", params=sorted(SCENES))
def comparison(
    request: pytest.FixtureRequest, gl_ctx: moderngl.Context, shaders: ShaderLibrary
) -> Iterator[Comparison]:
    before = gl_ctx.error
    assert before == "GL_NO_ERROR", before
    result = render_both(gl_ctx, shaders, request.param)
    assert gl_ctx.error == "GL_NO_ERROR"
    yield result


def test_scene_exercises_what_it_is_for(comparison: Comparison, gpu_ctx: moderngl.Context) -> None:
    modes, kinds, min_shadowed = EXPECTED[comparison.name]
    assert comparison.shadow_modes == modes
    assert comparison.region_kinds == kinds
    lit = lit_by_light(comparison.prepared, comparison.frame)
    reach = lit_by_light(comparison.prepared, comparison.frame, shadows=False)
    shadowed = int(np.sum(reach & ~lit))
    assert shadowed >= min_shadowed
    assert np.sum(comparison.cpu_radiance.max(axis=2) > 0) > 200, "too few lit pixels"


def test_distance_matches_cpu(comparison: Comparison, gpu_ctx: moderngl.Context) -> None:
    m = measure(comparison)
    assert m.hit_mismatch == 0, f"{m.hit_mismatch} pixels disagree on whether a surface is seen"
    assert m.distance_max_rel < DISTANCE_RTOL, m


def test_radiance_matches_cpu(comparison: Comparison, gpu_ctx: moderngl.Context) -> None:
    m = measure(comparison)
    assert m.lit_within >= LIT_FRACTION, m
    assert m.interior_mean_rel < RADIANCE_RTOL, m
    assert m.interior_max_rel < RADIANCE_RTOL, m


def test_radiance_alpha_marks_seen_surfaces(
    comparison: Comparison, gpu_ctx: moderngl.Context
) -> None:
    alpha = comparison.gpu_radiance[..., 3]
    seen = comparison.gpu_distance < 0.5 * FAR
    assert np.array_equal(alpha == 1.0, seen)
    assert np.all(alpha[~seen] == 0.0)


# ------------------------------------------------------------------------------------------
# Shadow maps sized from the film


def test_shadow_maps_follow_the_film(gpu_ctx: moderngl.Context, shaders: ShaderLibrary) -> None:
    """Smaller films get smaller maps (a 64² film a smaller spot map than a 512² one), in
    proportion to the film while neither is clamped (a receiver asks for texels in proportion
    to its pixels per metre, and every film of at least FOOTPRINT_RAYS² samples the same pixel
    rays), and each map is the size it says."""
    sides = (16, 32, 64, 128, 512)
    for name in ("spotlight_fog", "point_box_fog"):
        sizes = []
        for side in sides:
            prepared = prepare(dataclasses.replace(SCENES[name](), film=Film(side, side)))
            surface_pass = SurfacePass(gpu_ctx, shaders, prepared)
            try:
                (smap,) = surface_pass.shadow_maps
                cols, rows = CUBE_ATLAS if smap.mode == MAP_CUBE else (1, 1)
                assert smap.texture.size == (cols * smap.resolution, rows * smap.resolution)
                assert smap.resolution == shadow_map_resolution(prepared, 0)
                sizes.append(smap.resolution)
            finally:
                surface_pass.release()
        assert sizes == sorted(sizes), (name, sizes)
        assert SHADOW_MIN_RESOLUTION <= sizes[0] < sizes[-1] <= SHADOW_MAX_RESOLUTION, sizes
        for k in range(len(sides) - 1):
            (a, b), (na, nb) = sides[k : k + 2], sizes[k : k + 2]
            if a >= FOOTPRINT_RAYS and SHADOW_MIN_RESOLUTION < na and nb < SHADOW_MAX_RESOLUTION:
                assert nb * a == na * b, (name, sizes)
        if name == "spotlight_fog":
            assert sizes[sides.index(64)] < sizes[sides.index(512)], sizes


def test_spot_map_gives_its_texels_per_pixel_under_the_light() -> None:
    # By hand, spotlight_fog on a 512² film: the floor under the spot, (0, 0, 0), is 2.4 m from
    # the light, faces it (cos 1), and is seen from (0, 1, 4) at √17 m and cos 1/√17; a pixel
    # there is √17 · 2 tan 20° / 512 / (1/√17) m wide and a texel 2 tan 20° · 2.4 m / N, so
    # N ≥ 2.4 · 512 / 17 ≈ 72 texels give it one texel per pixel (TEXELS_PER_PIXEL asked).
    prepared = prepare(dataclasses.replace(spotlight_fog(), film=Film(512, 512)))
    assert shadow_map_resolution(prepared, 0) >= TEXELS_PER_PIXEL * 2.4 * 512 / 17


def test_receiver_free_light_gets_the_floor() -> None:
    # A spot aimed away from everything the camera sees needs no texels beyond the floor.
    scene = spotlight_fog()
    light = dataclasses.replace(scene.lights[0], direction=(0.0, 1.0, 0.0))
    prepared = prepare(dataclasses.replace(scene, lights=(light,)))
    assert shadow_map_resolution(prepared, 0) == SHADOW_MIN_RESOLUTION


@pytest.mark.parametrize("name", ["spotlight_fog", "point_box_fog", "directional_sphere_medium"])
def test_small_film_matches_cpu(
    name: str, gl_ctx: moderngl.Context, gpu_ctx: moderngl.Context, shaders: ShaderLibrary
) -> None:
    # Half the comparison film: maps half as fine (or the floor), the same tolerances.
    c = render_both(gl_ctx, shaders, name, Film(WIDTH // 2, HEIGHT // 2))
    big = prepare(SCENES[name]())
    assert c.shadow_resolutions[0] <= shadow_map_resolution(big, 0)
    m = measure(c)
    assert m.lit > 50, m
    assert m.lit_within >= LIT_FRACTION, m
    assert m.interior_mean_rel < RADIANCE_RTOL, m
    assert m.interior_max_rel < RADIANCE_RTOL, m


def test_sphere_medium_is_its_tessellation() -> None:
    # The CPU traces the icosphere, so the pass must too: its chord planes are the faces.
    prepared = prepare(directional_sphere_medium())
    regions, reason = medium_regions(prepared)
    assert reason is None
    (sphere,) = regions
    assert sphere.kind == REGION_POLYTOPE
    tris = prepared.triangles[prepared.triangle_surface == 1]
    assert len(sphere.planes) == len(tris)
    rel = tris - sphere.lo
    dist = np.einsum("pc,ptc->pt", sphere.planes[:, :3], rel)
    np.testing.assert_allclose(dist, sphere.planes[:, 3:4] * np.ones((1, 3)), atol=1e-12)
    np.testing.assert_allclose(sphere.sigma_t, [0.7, 1.0, 1.3])


def test_opaque_boundaries_add_no_region() -> None:
    # spotlight_fog's diffuse sphere has vacuum inside the fog, but a visible light leg never
    # crosses it, so only the fog box is a region.
    regions, reason = medium_regions(prepare(spotlight_fog()))
    assert reason is None
    assert [r.label for r in regions] == ["medium[0].box"]


def test_region_search_memory_does_not_grow_with_the_square_of_the_tessellation() -> None:
    # spotlight_fog's sphere has 5120 faces (7680 corners after sharing): checking every
    # corner against every face plane at once took a 5120 x 15360 float64 table (629 MB,
    # most of the GPU backend's peak). Blocked, the search stays within a few blocks.
    prepared = prepare(spotlight_fog())
    assert int(np.sum(prepared.triangle_surface == 1)) == 5120
    tracemalloc.start()
    try:
        medium_regions(prepared)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 64 * 2**20, f"{peak / 2**20:.0f} MB"


def test_polytope_rejects_a_dented_sphere() -> None:
    # The blocked convexity check must still see one corner pushed inward: the faces around
    # it then have corners outside their neighbours' planes.
    tris, normals = _icosphere_faces()
    center = np.zeros(3)
    assert not isinstance(_polytope(tris, normals, center, "shape[0]"), str)
    corner = tris[0, 0].copy()
    dented = np.where(np.all(tris == corner, axis=2)[..., None], 0.8 * corner, tris)
    reason = _polytope(dented, normals, center, "shape[0]")
    assert isinstance(reason, str) and "convex" in reason


def _icosphere_faces() -> tuple[np.ndarray, np.ndarray]:
    prepared = prepare(spotlight_fog())
    mask = prepared.triangle_surface == 1
    center = np.array([0.15, 1.3, 0.0])
    return prepared.triangles[mask] - center, prepared.triangle_normal[mask]


# ------------------------------------------------------------------------------------------
# Unsupported scenes and layouts


TETRA_OBJ = """v 0 0 0
v 1 0 0
v 0 1 0
v 0 0 1
f 1 3 2
f 1 2 4
f 1 4 3
f 2 3 4
"""


def mesh_medium_scene(tmp_path: Path) -> Scene:
    (tmp_path / "tetra.obj").write_text(TETRA_OBJ)
    data: dict[str, Any] = {
        "film": {"width": 16, "height": 12},
        "camera": {"position": [0.3, 0.3, 3.0], "look_at": [0.3, 0.3, 0.0]},
        "light": [{"type": "point", "position": [0.0, 2.0, 1.0], "power": [1.0, 1.0, 1.0]}],
        "medium": [
            {
                "name": "ink",
                "type": "homogeneous",
                "sigma_a": [1.0, 1.0, 1.0],
                "sigma_s": [0.0, 0.0, 0.0],
            }
        ],
        "shape": [
            {
                "type": "quad",
                "center": [0.0, -0.5, 0.0],
                "normal": [0.0, 1.0, 0.0],
                "size": [4.0, 4.0],
            },
            {"type": "mesh", "file": "tetra.obj", "material": {"type": "null"}, "interior": "ink"},
        ],
    }
    return scene_from_dict(data, base_dir=tmp_path)


def test_mesh_bounded_medium_is_unsupported(
    gpu_ctx: moderngl.Context, shaders: ShaderLibrary, tmp_path: Path
) -> None:
    prepared = prepare(mesh_medium_scene(tmp_path))
    surface_pass = SurfacePass(gpu_ctx, shaders, prepared, shadow_resolution=64)
    try:
        assert surface_pass.supported is False
        assert "ink" in surface_pass.unsupported_reason
        assert "mesh" in surface_pass.unsupported_reason
        assert surface_pass.shadow_maps == ()
        # The visibility half still works: the beams need the distance.
        frame = trace_camera(prepared, (0.0, 0.0))
        camera_textures = CameraTextures(gpu_ctx, 16, 12)
        camera_textures.upload(frame.walk, prepared.media.sigma_t)
        surface_pass.execute(prepared.camera, (0.0, 0.0), camera_textures, 1e-3, 1e3)
        distance = surface_pass.read_distance()
        cpu = frame.walk.end_t.reshape(12, 16)
        seen = np.isfinite(cpu) & ~silhouette_pixels(cpu)
        np.testing.assert_allclose(distance[seen], cpu[seen], rtol=DISTANCE_RTOL)
        assert np.all(surface_pass.read_radiance() == 0.0)
        camera_textures.release()
    finally:
        surface_pass.release()


def test_grid_media_leave_the_analytic_regions_to_the_light_maps() -> None:
    """A grid medium's box is no analytic region (its σt varies; the light-space deep shadow
    maps carry it), while the homogeneous media keep theirs."""
    prepared = prepare(point_box_fog())
    regions, reason = medium_regions(prepared)
    assert reason is None and regions
    media = dataclasses.replace(prepared.media, heterogeneous=np.ones(prepared.media.count, bool))
    regions, reason = medium_regions(dataclasses.replace(prepared, media=media))
    assert reason is None and regions == ()


def test_opaque_mesh_with_camera_outside_is_supported(tmp_path: Path) -> None:
    (tmp_path / "tetra.obj").write_text(TETRA_OBJ)
    scene = scene_from_dict(
        {
            "camera": {"position": [0.3, 0.3, 3.0], "look_at": [0.3, 0.3, 0.0]},
            "light": [{"type": "point", "position": [0.0, 2.0, 1.0], "power": [1.0, 1.0, 1.0]}],
            "medium": [
                {
                    "name": "fog",
                    "type": "homogeneous",
                    "sigma_a": [0.1, 0.1, 0.1],
                    "sigma_s": [0.1, 0.1, 0.1],
                    "box": {"min": [-2.0, -2.0, -2.0], "max": [2.0, 2.0, 2.0]},
                }
            ],
            "shape": [{"type": "mesh", "file": "tetra.obj"}],
        },
        base_dir=tmp_path,
    )
    regions, reason = medium_regions(prepare(scene))
    assert reason is None
    assert [r.label for r in regions] == ["medium[0].box"]


def test_camera_moved_after_construction(gpu_ctx: moderngl.Context, shaders: ShaderLibrary) -> None:
    # The pass re-uploads its eye-relative positions when execute() gets another eye; the
    # light-relative shadow maps stay as built.
    prepared = prepare(point_box_fog())
    surface_pass = SurfacePass(gpu_ctx, shaders, prepared, shadow_resolution=1024)
    camera_textures = CameraTextures(gpu_ctx, WIDTH, HEIGHT)
    try:
        moved = PinholeCamera.from_scene(
            Camera(position=(-1.5, 2.0, 3.5), look_at=(0.2, 0.2, -0.5), fov=50.0),
            prepared.scene.film,
        )
        for camera, jitter in ((prepared.camera, (0.0, 0.0)), (moved, (-0.4, 0.1))):
            scene_view = dataclasses.replace(prepared, camera=camera)
            frame = trace_camera(scene_view, jitter)
            camera_textures.upload(frame.walk, prepared.media.sigma_t)
            surface_pass.execute(camera, jitter, camera_textures, 1e-3, 1e3)
            c = Comparison(
                "moved",
                scene_view,
                frame,
                surface_pass.read_distance().copy(),
                surface_pass.read_radiance().copy(),
                (),
                (),
            )
            m = measure(c)
            assert m.hit_mismatch == 0 and m.distance_max_rel < DISTANCE_RTOL, m
            assert m.lit_within >= LIT_FRACTION and m.interior_mean_rel < RADIANCE_RTOL, m
    finally:
        camera_textures.release()
        surface_pass.release()


# GL enums of the program interface query (GL 4.3), for the layout checks below.
_GL_UNIFORM, _GL_BUFFER_VARIABLE = 0x92E1, 0x92E5
_GL_OFFSET, _GL_ARRAY_STRIDE, _GL_TOP_LEVEL_ARRAY_STRIDE = 0x92FC, 0x92FE, 0x930D
_GL_INVALID_INDEX = 0xFFFFFFFF


def _resource(gl: ctypes.CDLL, program: int, interface: int, name: str, prop: int) -> int | None:
    index = gl.glGetProgramResourceIndex(program, interface, name.encode())
    if index == _GL_INVALID_INDEX:
        return None
    props = (ctypes.c_uint * 1)(prop)
    out = (ctypes.c_int * 1)()
    gl.glGetProgramResourceiv(program, interface, index, 1, props, 1, None, out)
    return int(out[0])


def test_block_layouts_match_the_driver(gpu_ctx: moderngl.Context, shaders: ShaderLibrary) -> None:
    # STYLE.md rule 4: every numpy record dtype equals the driver's block layout.
    prepared = prepare(directional_sphere_medium())
    surface_pass = SurfacePass(gpu_ctx, shaders, prepared, shadow_resolution=64)
    try:
        program = surface_pass.shade_program
        assert program["LightBlock"].size == prepared.lights.count * LIGHT_RECORD_DTYPE.itemsize
        assert (
            program["RegionBlock"].size == len(surface_pass.regions) * REGION_RECORD_DTYPE.itemsize
        )
        try:
            gl = ctypes.CDLL(ctypes.util.find_library("OpenGL") or "libOpenGL.so.0")
        except OSError:
            reason = "no libOpenGL (Debian: libopengl0) to query member offsets with"
            if expect_gpu():
                pytest.fail(f"BEAMVIZ_EXPECT_LLVMPIPE=1 but {reason}; scripts/setup.sh "
                            "installs it")
            pytest.skip(reason)
        gl.glGetProgramResourceIndex.restype = ctypes.c_uint
        checks = [
            (_GL_UNIFORM, "lights[0]", LIGHT_RECORD_DTYPE),
            (_GL_UNIFORM, "regions[0]", REGION_RECORD_DTYPE),
            (_GL_BUFFER_VARIABLE, "triangles[0]", TRIANGLE_RECORD_DTYPE),
        ]
        for interface, prefix, dtype in checks:
            for field in dtype.names:
                offset = _resource(gl, program.glo, interface, f"{prefix}.{field}", _GL_OFFSET)
                assert offset == dtype.fields[field][1], (prefix, field, offset)
        stride = _resource(
            gl, program.glo, _GL_BUFFER_VARIABLE, "triangles[0].normal", _GL_TOP_LEVEL_ARRAY_STRIDE
        )
        assert stride == TRIANGLE_RECORD_DTYPE.itemsize
        stride = _resource(gl, program.glo, _GL_BUFFER_VARIABLE, "planes[0]", _GL_ARRAY_STRIDE)
        assert stride == PLANE_DTYPE.itemsize
    finally:
        surface_pass.release()


def test_no_shadow_maps_without_diffuse_surfaces(gpu_ctx):
    """The plan's shadow_maps stage: a scene with only specular surfaces builds none, and
    still renders its medium."""
    import copy

    from beamviz.render import Renderer
    from beamviz.render_gpu import GpuBackend
    from tests.scenes import FOG_BOX

    data = copy.deepcopy(FOG_BOX)
    data["shape"] = [{"type": "sphere", "center": [0.0, -1.0, 0.0], "radius": 0.5,
                      "material": {"type": "mirror"}}]
    prepared = prepare(scene_from_dict(data))
    renderer = Renderer(prepared, GpuBackend(prepared, gpu_ctx))
    try:
        assert renderer.backend.surface_pass.shadow_maps == ()
        renderer.run(1)
    finally:
        renderer.close()
    assert np.all(np.isfinite(renderer.image)) and renderer.image.max() > 0
