"""A beamviz scene as a Mitsuba 3 scene, for reference images from an independent renderer.

`convert(prepared)` builds a plain-data description (`MitsubaSpec`: JSON-able, hashable, no
Mitsuba import) that `MitsubaSpec.load()` turns into a `mi.Scene` rendered by Mitsuba's
volumetric path tracer. Features without an exact Mitsuba equivalent are refused with one line
naming the feature (`UnsupportedFeatureError`, a `SceneError`, so the command line prints it and
exits 2).

The mapping, and why each piece is exact:

- **Camera.** `perspective` (a `thinlens` of the same aperture radius and focus plane for a
  camera with a lens) with `fov_axis = "y"` and the same vertical fov, placed by
  Mitsuba's `look_at(position, look_at, up)`, `hdrfilm` of the same size with a `box` pixel
  filter (beamviz's per-pass jitter is a uniform offset inside the pixel, i.e. a box filter;
  with jitter off beamviz samples pixel centres and differs by the pixel footprint only).
  Mitsuba's film row 0 is the top and its camera is not mirrored (checked by
  tests/reference/test_mitsuba_scene.py with an asymmetric scene).
- **Lights.** `point` with `intensity = Φ/4π`. `spot` with `intensity = Φ/(2π(1 − cos θ))`
  (beamviz's uniform intensity inside the cone; Mitsuba's `intensity` is the radiant intensity
  on the axis) and `beam_width = cutoff_angle = θ`: Mitsuba's falloff is 1 for
  cos ≥ cos(beam_width) and 0 for cos ≤ cos(cutoff), so equal angles give beamviz's hard edge
  (the linear ramp between them has zero width; no 0·∞ is evaluated). Directional lights with
  an aperture are refused: Mitsuba's `directional` lights the whole scene, and a blocker with a
  hole would also block other lights and camera paths.
- **Media.** `homogeneous` with `sigma_t = σa + σs`, `albedo = σs/σt` and an `hg` phase
  function (Mitsuba evaluates HG at dot(wo, wi) with wi pointing back along the incident
  light, `1 + g² + 2g·dot`, so g > 0 is forward scattering, as in beamviz). A medium box is a
  `cube` with a `null` BSDF and the medium as `interior`. A grid medium is `heterogeneous`:
  its `sigma_t` a `gridvolume` of the density (`trilinear`, Mitsuba's grid indexed [z, y, x]),
  mapped onto the grid's box, with `scale` = the grey σt and a constant `albedo` = σs/σt.
  Mitsuba's trilinear lookup puts voxel values at voxel centres and clamps to the edge
  voxels, as beamviz's does (the two agree to float32 rounding, checked by
  tests/reference/test_mitsuba_scene.py).
- **Surfaces.** Quads are `rectangle`s, spheres `sphere`s, boxes `cube`s, meshes the same
  triangles beamviz uses (a PLY written at load time), a diffuse mesh with beamviz's shading
  normals at its corners (`mesh_normals`), any other with flat ones, as beamviz shades
  them (docs/estimators.md, "Shading normals"). Diffuse and mirror BSDFs are wrapped in
  `twosided` (beamviz surfaces are two-sided; Mitsuba's are one-sided), dielectrics are
  `dielectric` with `int_ior = ior`, `ext_ior = 1`. Every shape gets the interior and exterior
  media that beamviz's `prepare` assigns to its two sides (a shape standing in fog must name
  the fog, or Mitsuba's paths leaving it would continue in vacuum).
- **Depth.** Mitsuba's `max_depth` counts interactions plus one (1: emitters seen directly,
  2: direct light). A beamviz light path stores beams after up to `max_bounces` scattering
  events and the camera-side blur is one more interaction, so medium radiance holds paths of up
  to `max_bounces + 1` interactions: `max_depth = max_bounces + 2`. With `max_bounces = 0`
  this is exact single scattering plus direct light on surfaces, in both renderers, for any
  diffuse, mirror or dielectric surfaces the camera does not see through (specular surfaces
  only block light; Mitsuba's NEE is blocked by them as beamviz's shadow rays are).

With `max_bounces ≥ 1` both renderers hold indirect light on diffuse surfaces (beamviz's
from surface photons, with light paths of the same length: a photon stored after k ≤
max_bounces scattering events and seen by the camera on a diffuse surface is k + 1
interactions). One known mismatch remains, which `convert` refuses:

- A path tracer cannot find light from a point or spot light reflected or refracted by a mirror
  or dielectric (no connection through a delta BSDF to a delta light), which beamviz's light
  paths carry into the medium. Refused unless `allow_mismatch=True`.
- beamviz counts a camera path's specular events apart (`render.camera_depth`) from the
  light path's (`max_bounces`); Mitsuba's one `max_depth` counts both. Where the camera sees
  a mirror or dielectric with camera_depth > 0 no depth matches (with max_depth 2 the
  mirror is black in Mitsuba and shows the fog in beamviz). Refused unless
  `allow_mismatch=True`; camera_depth = 0 compares the two as before.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from beamviz.errors import SceneError
from beamviz.numerics import ISOTROPIC_G  # |g| below it is written as Mitsuba's `isotropic`
from beamviz.plan import plan_for
from beamviz.raycast import MISS
from beamviz.scene import geometry
from beamviz.scene import model as m
from beamviz.scene.geometry import look_at_matrix
from beamviz.scene.prepare import VACUUM, PreparedScene

CONVERTER_VERSION = 1  # bump when the mapping changes, so cached references are re-rendered


class UnsupportedFeatureError(SceneError):
    """A scene feature with no exact Mitsuba equivalent (one line: file, key, feature)."""


def mitsuba_max_depth(max_bounces: int) -> int:
    """Mitsuba `max_depth` that holds the same light paths as beamviz's `max_bounces`.

    Mitsuba counts interactions + 1 (max_depth 2 = direct light / single scattering); beamviz
    medium radiance has up to max_bounces light-side events plus the camera-side blur.
    """
    return int(max_bounces) + 2


@dataclass(frozen=True)
class MitsubaSpec:
    """A Mitsuba scene as plain data.

    scene : the `mi.load_dict` dictionary, except that transforms are written as
        ``{"__matrix__": 4×4 nested list}``, mesh shapes as ``{"type": "ply",
        "__mesh__": k}`` (index into `meshes`) and density grids as ``{"__volume__": k}``
        (index into `volumes`), so it is JSON-able and hashable.
    meshes : (T, 3, 3) float64 triangles of the mesh shapes.
    mesh_normals : per mesh, (T, 3, 3) float64 shading normals at its corners, or None for
        flat normals (all flat where empty).
    volumes : (nx, ny, nz) float32 density grids of the grid media.
    max_depth : the integrator's depth (also inside `scene`).
    notes : known differences from beamviz accepted for this scene (empty when exact).
    """

    scene: dict[str, Any]
    meshes: tuple[np.ndarray, ...]
    max_depth: int
    notes: tuple[str, ...]
    volumes: tuple[np.ndarray, ...] = ()
    mesh_normals: tuple[np.ndarray | None, ...] = ()

    def fingerprint(self, **extra: Any) -> str:
        """SHA-256 of the description, the mesh triangles, the converter version and `extra`
        (spp, seed, variant: whatever else decides the rendered image)."""
        digest = hashlib.sha256()
        digest.update(json.dumps({"scene": self.scene, "version": CONVERTER_VERSION,
                                  "extra": extra}, sort_keys=True).encode())
        for tris in self.meshes:
            digest.update(np.ascontiguousarray(tris, np.float64).tobytes())
        for normals in self.mesh_normals:
            if normals is not None:
                digest.update(np.ascontiguousarray(normals, np.float64).tobytes())
        for grid in self.volumes:
            digest.update(repr(grid.shape).encode())
            digest.update(np.ascontiguousarray(grid, np.float32).tobytes())
        return digest.hexdigest()

    def with_sampler(self, spp: int) -> MitsubaSpec:
        scene = json.loads(json.dumps(self.scene))
        scene["sensor"]["sampler"]["sample_count"] = int(spp)
        return MitsubaSpec(scene, self.meshes, self.max_depth, self.notes, self.volumes,
                           self.mesh_normals)

    def to_dict(self, workdir: str | Path) -> dict[str, Any]:
        """The `mi.load_dict` dictionary (Mitsuba's variant must be set); mesh PLY files are
        written into `workdir`, which must outlive the load."""
        import mitsuba as mi

        workdir = Path(workdir)

        def build(node: Any) -> Any:
            if isinstance(node, dict):
                if "__matrix__" in node:
                    return mi.ScalarTransform4f(np.asarray(node["__matrix__"], float))
                if "__mesh__" in node:
                    path = workdir / f"mesh{node['__mesh__']}.ply"
                    k = node["__mesh__"]
                    normals = self.mesh_normals[k] if self.mesh_normals else None
                    write_ply(path, self.meshes[k], normals)
                    rest = {k: build(v) for k, v in node.items() if k != "__mesh__"}
                    return {**rest, "filename": str(path)}
                if "__volume__" in node:
                    grid = self.volumes[node["__volume__"]]
                    return mi.VolumeGrid(np.ascontiguousarray(grid.transpose(2, 1, 0))[..., None])
                return {k: build(v) for k, v in node.items()}
            return node

        return build(self.scene)

    def load(self, workdir: str | Path) -> Any:
        """`mi.Scene` of this description (Mitsuba's variant must be set)."""
        import mitsuba as mi

        return mi.load_dict(self.to_dict(workdir))


def write_ply(path: Path, triangles: np.ndarray, normals: np.ndarray | None = None) -> None:
    """Binary little-endian PLY of unshared triangles (T, 3, 3), with the vertex normals
    (T, 3, 3) at their corners when given (flat normals in Mitsuba without)."""
    tris = np.asarray(triangles, np.float32).reshape(-1, 3)
    n_faces = len(tris) // 3
    columns = "property float x\nproperty float y\nproperty float z\n"
    if normals is not None:
        columns += "property float nx\nproperty float ny\nproperty float nz\n"
        tris = np.concatenate([tris, np.asarray(normals, np.float32).reshape(-1, 3)], axis=1)
    header = (f"ply\nformat binary_little_endian 1.0\nelement vertex {len(tris)}\n"
              f"{columns}"
              f"element face {n_faces}\nproperty list uchar int vertex_indices\nend_header\n")
    faces = np.zeros(n_faces, dtype=[("n", "u1"), ("v", "<i4", (3,))])
    faces["n"] = 3
    faces["v"] = np.arange(3 * n_faces, dtype=np.int32).reshape(-1, 3)
    path.write_bytes(header.encode("ascii") + tris.astype("<f4").tobytes() + faces.tobytes())


def _matrix(mat: np.ndarray) -> dict[str, Any]:
    return {"__matrix__": np.asarray(mat, float).tolist()}


def _rgb(value) -> dict[str, Any]:
    return {"type": "rgb", "value": [float(v) for v in value]}


def _ref(medium: int) -> dict[str, Any]:
    return {"type": "ref", "id": f"medium{medium}"}


def _bsdf(material: m.Material) -> dict[str, Any]:
    if isinstance(material, m.Diffuse):
        return {"type": "twosided", "bsdf": {"type": "diffuse",
                                             "reflectance": _rgb(material.albedo)}}
    if isinstance(material, m.Mirror):
        return {"type": "twosided", "bsdf": {"type": "conductor", "material": "none"}}
    if isinstance(material, m.Dielectric):
        return {"type": "dielectric", "int_ior": float(material.ior), "ext_ior": 1.0}
    return {"type": "null"}


def _geometry(shape: m.Shape, index: int, prepared: PreparedScene,
              meshes: list[np.ndarray], mesh_normals: list[np.ndarray | None]) -> dict[str, Any]:
    g = shape.geometry
    if isinstance(g, m.Quad):
        # Same frame as beamviz's quad_triangles: w edge along the tangent, normal kept.
        n = geometry._unit(g.normal)
        t = geometry.any_perpendicular(n) if g.tangent is None else np.asarray(g.tangent, float)
        t = geometry._unit(t - n * np.dot(t, n))
        b = np.cross(n, t)
        mat = np.eye(4)
        mat[:3, 0], mat[:3, 1], mat[:3, 2] = 0.5 * g.size[0] * t, 0.5 * g.size[1] * b, n
        mat[:3, 3] = g.center
        return {"type": "rectangle", "to_world": _matrix(mat)}
    if isinstance(g, m.Sphere):
        return {"type": "sphere", "center": [float(c) for c in g.center],
                "radius": float(g.radius)}
    if isinstance(g, m.BoxShape):
        return {"type": "cube", "to_world": _matrix(_box_matrix(g.min, g.max))}
    # A mesh: exactly the triangles beamviz traces (its file read, transformed, oriented).
    mine = prepared.triangle_surface == index
    meshes.append(prepared.triangles[mine])
    smooth = isinstance(shape.material, m.Diffuse)  # beamviz shades only diffuse ones so
    mesh_normals.append(prepared.vertex_normal[mine] if smooth else None)
    return {"type": "ply", "__mesh__": len(meshes) - 1, "face_normals": not smooth}


def _box_matrix(lo, hi) -> np.ndarray:
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    mat = np.diag([*(0.5 * (hi - lo)), 1.0])
    mat[:3, 3] = 0.5 * (hi + lo)
    return mat


def _medium(medium: m.Medium, index: int, prepared: PreparedScene,
            volumes: list[np.ndarray]) -> dict[str, Any]:
    sa, ss = np.asarray(medium.sigma_a, float), np.asarray(medium.sigma_s, float)
    st = sa + ss
    albedo = np.divide(ss, st, out=np.zeros(3), where=st > 0)
    phase = ({"type": "isotropic"} if abs(medium.g) < ISOTROPIC_G
             else {"type": "hg", "g": float(medium.g)})
    # Mitsuba reads an RGB σt as a reflectance (each channel must be in [0, 1]), so the
    # channels are written relative to the largest one, which goes into `scale`.
    scale = float(st.max()) if st.max() > 0 else 1.0
    if isinstance(medium, m.GridMedium):
        volumes.append(prepared.media.grids[index])
        lo, hi = prepared.media.grid_min[index], prepared.media.grid_max[index]
        unit_to_box = np.diag([*(hi - lo), 1.0])  # gridvolume's [0, 1]³ onto the grid box
        unit_to_box[:3, 3] = lo
        density = {"type": "gridvolume", "grid": {"__volume__": len(volumes) - 1},
                   "filter_type": "trilinear", "to_world": _matrix(unit_to_box)}
        # Extinction is grey (the loader checks), so σt(x) = scale · density(x) exactly.
        return {"type": "heterogeneous", "sigma_t": density, "albedo": _rgb(albedo),
                "scale": scale, "phase": phase, "sample_emitters": True}
    return {"type": "homogeneous", "sigma_t": _rgb(st / scale), "albedo": _rgb(albedo),
            "scale": scale, "phase": phase, "sample_emitters": True}


def _light(light: m.Light, index: int, source: str) -> dict[str, Any]:
    if isinstance(light, m.PointLight):
        return {"type": "point", "position": [float(c) for c in light.position],
                "intensity": _rgb(np.asarray(light.power, float) / (4.0 * np.pi))}
    if isinstance(light, m.SpotLight):
        d = geometry._unit(light.direction)
        up = geometry.any_perpendicular(d)
        cos_max = np.cos(np.radians(light.cone_angle))
        intensity = np.asarray(light.power, float) / (2.0 * np.pi * (1.0 - cos_max))
        pos = np.asarray(light.position, float)
        return {"type": "spot", "to_world": _matrix(look_at_matrix(pos, pos + d, up)),
                "cutoff_angle": float(light.cone_angle), "beam_width": float(light.cone_angle),
                "intensity": _rgb(intensity)}
    raise UnsupportedFeatureError(
        source, f"light[{index}]",
        "a directional light with an aperture has no exact Mitsuba equivalent (Mitsuba's "
        "'directional' lights the whole scene); the reference cannot render this scene")


def convert(prepared: PreparedScene, *, spp: int = 64, allow_mismatch: bool = False
            ) -> MitsubaSpec:
    """The Mitsuba description of `prepared.scene` (see the module docstring).

    spp : samples per pixel written into the sampler (the renderer may override it).
    allow_mismatch : convert scenes whose Mitsuba render is known to differ from beamviz's
        (specular surfaces with max_bounces ≥ 1) instead of refusing them; the difference is
        described in `notes`.
    """
    scene = prepared.scene
    source = scene.source
    notes: list[str] = []
    max_bounces = scene.render.max_bounces
    max_depth = mitsuba_max_depth(max_bounces)
    out: dict[str, Any] = {"type": "scene",
                           "integrator": {"type": "volpath", "max_depth": max_depth}}
    volumes: list[np.ndarray] = []
    for i, medium in enumerate(scene.media):
        out[f"medium{i}"] = _medium(medium, i, prepared, volumes)

    cam = scene.camera
    extent = max(prepared.extent, 1e-6)
    sensor: dict[str, Any] = {
        "type": "perspective", "fov_axis": "y", "fov": float(cam.fov),
        "near_clip": 1e-4 * extent, "far_clip": 1e4 * extent,
        "to_world": _matrix(look_at_matrix(cam.position, cam.look_at, cam.up)),
        "film": {"type": "hdrfilm", "width": scene.film.width, "height": scene.film.height,
                 "rfilter": {"type": "box"}, "pixel_format": "rgb",
                 "component_format": "float32"},
        "sampler": {"type": "independent", "sample_count": int(spp)},
    }
    lens_radius = float(getattr(prepared.camera, "lens_radius", 0.0))
    if lens_radius > 0:
        # Both sample the lens disk uniformly and focus on the plane at focus_distance along
        # the view axis (beamviz: one lens point per pass; Mitsuba: one per sample).
        sensor.update(type="thinlens", aperture_radius=lens_radius,
                      focus_distance=float(prepared.camera.focus_distance))
    if prepared.camera_medium != VACUUM:
        sensor["medium"] = _ref(prepared.camera_medium)
    out["sensor"] = sensor

    for i, light in enumerate(scene.lights):
        out[f"light{i}"] = _light(light, i, source)

    meshes: list[np.ndarray] = []
    mesh_normals: list[np.ndarray | None] = []
    surfaces = prepared.surfaces
    for i, shape in enumerate(scene.shapes):
        mat = shape.material
        if max_bounces >= 1 and isinstance(mat, m.Mirror | m.Dielectric):
            problem = (f"a {mat.type} surface with max_bounces = {max_bounces}: a path tracer "
                       "cannot find point/spot light reflected or refracted by it (beamviz's "
                       "light paths can)")
            if not allow_mismatch:
                raise UnsupportedFeatureError(source, f"shape[{i}]", problem + "; use "
                                         "max_bounces = 0 or a diffuse material")
            notes.append(f"shape[{i}]: {problem}")
        entry = _geometry(shape, i, prepared, meshes, mesh_normals)
        entry["bsdf"] = _bsdf(mat)
        outside, inside = int(surfaces.front_medium[i]), int(surfaces.back_medium[i])
        if outside != VACUUM:
            entry["exterior"] = _ref(outside)
        if inside != VACUUM:
            entry["interior"] = _ref(inside)
        out[f"shape{i}"] = entry
    camera_paths = plan_for(prepared).camera_paths
    if camera_paths.on:
        problem = (f"the camera sees mirror/dielectric surfaces with render.camera_depth = "
                   f"{scene.render.camera_depth} ({camera_paths.why}): Mitsuba's max_depth "
                   "counts camera-side specular events with the light path's, so no depth "
                   "holds the same paths as beamviz")
        if not allow_mismatch:
            raise UnsupportedFeatureError(source, "render.camera_depth", problem + "; set "
                                          "camera_depth = 0 to compare")
        notes.append(problem)
    for i, medium in enumerate(scene.media):
        if medium.box is not None:
            out[f"medium{i}_box"] = {"type": "cube", "bsdf": {"type": "null"},
                                     "interior": _ref(i),
                                     "to_world": _matrix(_box_matrix(medium.box.min,
                                                                     medium.box.max))}
    return MitsubaSpec(out, tuple(meshes), max_depth, tuple(notes), tuple(volumes),
                       tuple(mesh_normals))


def surface_pixels(prepared: PreparedScene) -> np.ndarray:
    """(H, W) bool: pixels whose centre ray ends on a visible (non-null) surface."""
    from beamviz.tracing import walk

    cam = prepared.camera
    dirs = cam.pixel_directions()
    origins = np.broadcast_to(cam.position, dirs.shape)
    w = walk(prepared, origins, dirs, np.full(len(dirs), prepared.camera_medium))
    return (w.end_triangle != MISS).reshape(cam.height, cam.width)
