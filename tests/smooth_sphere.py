"""A diffuse sphere under a directional light, as an analytic sphere or as a mesh file, and
the closed form of its direct light: L = (ρ/π) E max(0, n·l), n the sphere's own normal
(x − c)/R at the point seen. A tessellated sphere shaded with interpolated vertex normals
must match it away from the terminator and the silhouette; shaded with its facets' normals
it is off by the facets' tilt (several per cent at this tessellation)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh

from beamviz.scene.load import scene_from_dict
from beamviz.scene.model import Scene

CENTER, RADIUS = np.array([0.1, 0.0, -0.2]), 0.6
ALBEDO = np.array([0.8, 0.5, 0.3])
IRRADIANCE = np.array([3.0, 3.0, 3.0])  # W/m² across the aperture
TO_LIGHT = np.array([0.5, 0.6, 0.62]) / np.linalg.norm([0.5, 0.6, 0.62])
SIZE = 48
# Pixels kept for the comparison: lit at more than this cosine (at the terminator the
# facets, which still decide the side, cut the light off where the sphere would not), and
# seen at more than this cosine (a silhouette pixel sees the polygon, not the sphere).
MIN_LIGHT_COS, MIN_VIEW_COS = 0.15, 0.3


def write_mesh(folder: Path, *, with_normals: bool, segments: int = 40) -> str:
    """A UV sphere (a tessellation other than the analytic sphere's icosphere) of `segments`
    × `segments` quads as an OBJ: with its exact radial vertex normals, or with none
    (trimesh then makes smooth ones)."""
    mesh = trimesh.creation.uv_sphere(radius=RADIUS, count=[segments, segments])
    mesh.apply_translation(CENTER)
    name = f"uv_sphere{segments}{'_normals' if with_normals else ''}.obj"
    lines = [f"v {x:.17g} {y:.17g} {z:.17g}" for x, y, z in mesh.vertices]
    if with_normals:
        radial = (mesh.vertices - CENTER) / RADIUS
        lines += [f"vn {x:.17g} {y:.17g} {z:.17g}" for x, y, z in radial]
        lines += [f"f {a}//{a} {b}//{b} {c}//{c}" for a, b, c in mesh.faces + 1]
    else:
        lines += [f"f {a} {b} {c}" for a, b, c in mesh.faces + 1]
    (folder / name).write_text("\n".join(lines) + "\n")
    return name


def scene(folder: Path, shape: str, *, aperture_radius: float = 2.0,
          segments: int = 40) -> Scene:
    """shape: "sphere" (analytic), "mesh" (no normals in the file) or "mesh_normals"
    (a UV sphere of `segments`)."""
    if shape == "sphere":
        geometry = {"type": "sphere", "center": CENTER.tolist(), "radius": RADIUS}
    else:
        geometry = {"type": "mesh", "file": write_mesh(
            folder, with_normals=shape == "mesh_normals", segments=segments)}
    return scene_from_dict({
        "film": {"width": SIZE, "height": SIZE},
        "camera": {"position": [0.3, 0.4, 2.6], "look_at": CENTER.tolist(), "fov": 34},
        "render": {"beams_per_pass": 100, "max_bounces": 0, "seed": 2, "jitter": False},
        "light": [{"type": "directional", "direction": (-TO_LIGHT).tolist(),
                   "irradiance": IRRADIANCE.tolist(),
                   "aperture": {"center": (CENTER + 4.0 * TO_LIGHT).tolist(),
                                "radius": aperture_radius}}],
        "shape": [{**geometry, "material": {"type": "diffuse", "albedo": ALBEDO.tolist()}}],
    }, base_dir=folder)


def closed_form(points: np.ndarray, view_dirs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Radiance (N, 3) of the exact sphere at seen points (N, 3) of its tessellation, and
    which of them (N,) are away from the terminator and the silhouette."""
    normal = points - CENTER
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    cos_light = normal @ TO_LIGHT
    cos_view = -np.einsum("nc,nc->n", normal, view_dirs)
    radiance = ALBEDO / np.pi * IRRADIANCE * np.maximum(cos_light, 0.0)[:, None]
    return radiance, (cos_light > MIN_LIGHT_COS) & (cos_view > MIN_VIEW_COS)
