"""Shadow maps of the surface pass: one per light, built once per scene and light set (the
scene and lights being static), each an R32F texture of the linear distance from the light
to the nearest non-NULL surface (every diffuse, mirror or dielectric surface blocks, as the
CPU's shadow rays do).

A spot gets a perspective map over its cone, a point light or a spot wider than
`SPOT_CUBE_ANGLE` a cube (six 90° tiles in a 3 x 2 atlas), a directional light an
orthographic map over its aperture disk. Each map's tiles are sized from the film and the
light's seen receivers (`shadow_map_resolution`), not fixed. A perspective tile is the
square pinhole camera of its face, so its matrices are `PinholeCamera`'s.
"""

from __future__ import annotations

from dataclasses import dataclass

import moderngl
import numpy as np
import pyrr

from beamviz.gpu.layouts import MAP_CUBE, MAP_ORTHOGRAPHIC, MAP_PERSPECTIVE
from beamviz.gpu.shaders import set_uniform
from beamviz.gpu.targets import mat4_bytes
from beamviz.raycast import MISS
from beamviz.scene.camera import PinholeCamera, view_basis
from beamviz.scene.prepare import DIFFUSE, LIGHT_DIRECTIONAL, LIGHT_SPOT, PreparedScene
from beamviz.tracing import FAR, walk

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
#: passes/shadow_lookup.glsl picks f by the major axis and reads the rows from `cube_basis`.
CUBE_FACES = (
    ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0)),
    ((-1.0, 0.0, 0.0), (0.0, 1.0, 0.0)),
    ((0.0, 1.0, 0.0), (0.0, 0.0, 1.0)),
    ((0.0, -1.0, 0.0), (0.0, 0.0, 1.0)),
    ((0.0, 0.0, 1.0), (0.0, 1.0, 0.0)),
    ((0.0, 0.0, -1.0), (0.0, 1.0, 0.0)),
)
CUBE_ATLAS = (3, 2)  # tiles across, tiles up



def cube_basis() -> np.ndarray:
    """Rows (6, 3, 3) of every cube face's rotation (right, up, back)."""
    return np.stack([view_basis(np.array(f), np.array(u)) for f, u in CUBE_FACES])


def _light_to_clip(mode: int, rotation: np.ndarray, scale: float, resolution: int,
                   near: float, far: float) -> np.ndarray:
    """Light-relative positions to clip space for one tile (column vectors): the tile's
    square pinhole camera, or for a directional light the orthographic box over
    [-scale, scale]² and depths 0..far along the light."""
    if mode == MAP_ORTHOGRAPHIC:
        ortho = pyrr.matrix44.create_orthogonal_projection(-scale, scale, -scale, scale, 0.0,
                                                           far, dtype=np.float64).T
        view = np.eye(4)
        view[:3, :3] = rotation
        return ortho @ view
    right, up, back = rotation
    tile = PinholeCamera(np.zeros(3), -back, right, up, scale, resolution, resolution)
    return tile.world_to_clip_camera_relative(near, far)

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


def box_corners(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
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


def build_shadow_map(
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
    corners = box_corners(*prepared.bounds)
    extent = max(prepared.extent, 1e-6)
    mode = _map_mode(prepared, light)
    cols, rows = CUBE_ATLAS if mode == MAP_CUBE else (1, 1)
    resolution = int(min(resolution, max_texture // cols, max_texture // rows))

    # One texel of margin on each side, so every receiver inside the cone or the aperture
    # disk projects strictly inside the map.
    margin = 1.0 + 2.0 / resolution
    near = 0.0  # an orthographic map starts at the aperture plane
    if mode == MAP_ORTHOGRAPHIC:
        along = (corners - origin) @ axis
        depth_range = max(float(along.max()), 0.0) * 1.01 + 1e-6 * extent
        scale = _map_scale(prepared, light, mode) * margin
        rotation = view_basis(axis, np.array([0.0, 1.0, 0.0]))
        tiles = [(rotation, (0, 0))]
        texel_a, texel_b = 2.0 * scale / resolution, 0.0
    else:
        depth_range = float(np.linalg.norm(corners - origin, axis=1).max()) * 1.01 + 1e-6 * extent
        near = 1e-6 * depth_range
        if mode == MAP_PERSPECTIVE:
            scale = _map_scale(prepared, light, mode) * margin
            rotation = view_basis(axis, np.array([0.0, 1.0, 0.0]))
            tiles = [(rotation, (0, 0))]
        else:
            scale = 1.0
            rotation = np.eye(3)
            tiles = [(face, (f % cols, f // cols)) for f, face in enumerate(cube_basis())]
        texel_a, texel_b = 0.0, 2.0 * scale / resolution

    size = (cols * resolution, rows * resolution)
    texture = ctx.texture(size, 1, dtype="f4")
    texture.filter = (moderngl.NEAREST, moderngl.NEAREST)
    depth = ctx.depth_renderbuffer(size)
    fbo = ctx.framebuffer(color_attachments=[texture], depth_attachment=depth)
    # Light-relative positions, made in float64 (docs/theory.md 4.4, as the camera's are).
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
        set_uniform(program, "u_axis", tuple(axis))
        if vao is not None:
            for tile_rotation, (tx, ty) in tiles:
                program["u_light_to_clip"].write(mat4_bytes(
                    _light_to_clip(mode, tile_rotation, scale, resolution, near, depth_range)))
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
