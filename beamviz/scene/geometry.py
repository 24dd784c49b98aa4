"""Tessellation: every shape becomes triangles with outward-facing geometric normals.

The CPU ray engine and the GPU surface pass consume the same triangles, so both halves see
exactly the same surfaces (spheres included).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh

from beamviz.errors import SceneError
from beamviz.scene import model as m

SPHERE_SUBDIVISIONS = 4  # icosphere level 4: 5120 triangles, radial error < 0.1 %


def _unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v)


def any_perpendicular(n: np.ndarray) -> np.ndarray:
    """A unit vector perpendicular to unit vector `n` (Duff et al. 2017 branchless basis)."""
    sign = 1.0 if n[2] >= 0 else -1.0
    a = -1.0 / (sign + n[2])
    b = n[0] * n[1] * a
    return np.array([1.0 + sign * n[0] * n[0] * a, sign * b, -sign * n[0]])


def look_at_matrix(origin, target, up) -> np.ndarray:
    """Mitsuba's `look_at` as 4×4: local +z towards the target, +y up, +x = up × forward
    (the export to Mitsuba and the import from it share it)."""
    origin = np.asarray(origin, float)
    forward = np.asarray(target, float) - origin
    forward /= np.linalg.norm(forward)
    left = np.cross(np.asarray(up, float), forward)
    left /= np.linalg.norm(left)
    new_up = np.cross(forward, left)
    mat = np.eye(4)
    mat[:3, 0], mat[:3, 1], mat[:3, 2], mat[:3, 3] = left, new_up, forward, origin
    return mat


def quad_triangles(q: m.Quad) -> np.ndarray:
    n = _unit(q.normal)
    t = any_perpendicular(n) if q.tangent is None else np.asarray(q.tangent, float)
    t = _unit(t - n * np.dot(t, n))
    b = np.cross(n, t)
    c = np.asarray(q.center, float)
    hw, hh = 0.5 * q.size[0], 0.5 * q.size[1]
    p = [c - hw * t - hh * b, c + hw * t - hh * b, c + hw * t + hh * b, c - hw * t + hh * b]
    tris = np.array([[p[0], p[1], p[2]], [p[0], p[2], p[3]]])
    return _orient(tris, n)


def sphere_triangles(s: m.Sphere) -> np.ndarray:
    ico = trimesh.creation.icosphere(subdivisions=SPHERE_SUBDIVISIONS, radius=1.0)
    verts = np.asarray(ico.vertices, float) * s.radius + np.asarray(s.center, float)
    return verts[np.asarray(ico.faces)]


def box_triangles(lo, hi) -> np.ndarray:
    box = trimesh.creation.box(bounds=np.array([lo, hi], dtype=float))
    return np.asarray(box.vertices, float)[np.asarray(box.faces)]


def mesh_triangles(shape: m.MeshShape, base_dir: Path, *, closed: bool, source: str,
                   key: str) -> np.ndarray:
    path = base_dir / shape.file
    try:
        mesh = trimesh.load(path, force="mesh", process=True)
    except Exception as err:  # trimesh raises many kinds; all mean "cannot read this mesh"
        raise SceneError(source, f"{key}.file", f"cannot read mesh {path}: {err}") from None
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise SceneError(source, f"{key}.file", f"mesh {path} has no triangles")
    if closed:
        if not mesh.is_watertight:
            raise SceneError(source, f"{key}.interior",
                             f"mesh {path} is not watertight, so it cannot hold a medium")
        mesh.fix_normals()
    rot = trimesh.transformations.euler_matrix(*np.radians(shape.rotate), axes="sxyz")
    matrix = trimesh.transformations.translation_matrix(shape.translate) @ rot
    matrix = matrix @ np.diag([*shape.scale, 1.0])
    mesh.apply_transform(matrix)
    tris = np.asarray(mesh.vertices, float)[np.asarray(mesh.faces)]
    if not np.all(np.isfinite(tris)):
        raise SceneError(source, f"{key}.file", f"mesh {path} has non-finite vertices")
    return tris


def _orient(tris: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """Flip triangle winding so that the geometric normal points along `normal`."""
    ng = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])
    flip = ng @ normal < 0
    tris = tris.copy()
    tris[flip] = tris[flip][:, ::-1]
    return tris


def triangulate(shape: m.Shape, base_dir: Path, *, source: str, key: str) -> np.ndarray:
    """Triangles (T, 3, 3) float64 of one shape, counter-clockwise seen from outside."""
    g = shape.geometry
    if isinstance(g, m.Quad):
        return quad_triangles(g)
    if isinstance(g, m.Sphere):
        return sphere_triangles(g)
    if isinstance(g, m.BoxShape):
        return box_triangles(g.min, g.max)
    return mesh_triangles(g, base_dir, closed=shape.interior is not None, source=source, key=key)


def triangle_normals(tris: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit geometric normals (T, 3) and areas (T,) of triangles (T, 3, 3)."""
    ng = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])
    length = np.linalg.norm(ng, axis=1)
    keep = length > 0
    normals = np.zeros_like(ng)
    normals[keep] = ng[keep] / length[keep, None]
    return normals, 0.5 * length


def is_closed(tris: np.ndarray) -> bool:
    """Whether triangles (T, 3, 3) form a watertight surface (every edge shared twice)."""
    faces = np.arange(3 * len(tris)).reshape(-1, 3)
    return bool(trimesh.Trimesh(vertices=tris.reshape(-1, 3), faces=faces, process=True)
                .is_watertight)
