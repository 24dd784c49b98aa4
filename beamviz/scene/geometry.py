"""Tessellation: every shape becomes triangles with outward-facing geometric normals, and a
shading normal at each triangle corner.

The CPU ray engine and the GPU surface pass consume the same triangles, so both halves see
exactly the same surfaces (spheres included). Shading interpolates the corner normals across
each triangle (`interpolate_normals`); the geometric normal still decides sides
(docs/estimators.md, "Shading normals"). Corner normals are exact for the analytic shapes
(a quad's and a box face's own normal, a sphere's radius), the file's own for a mesh that
has them (OBJ `vn`, PLY `nx ny nz`), and trimesh's smooth vertex normals for one that has
none.
"""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

import numpy as np
import trimesh

from beamviz.errors import SceneError
from beamviz.scene import model as m

SPHERE_SUBDIVISIONS = 4  # icosphere level 4: 5120 triangles, radial error < 0.1 %


class Tessellation(NamedTuple):
    """One shape as triangles: corners (T, 3, 3) float64, counter-clockwise seen from outside,
    and unit shading normals (T, 3, 3) float64 at those corners, on the outside."""

    triangles: np.ndarray
    normals: np.ndarray


def _flat(tris: np.ndarray) -> Tessellation:
    """Triangles whose corners all take their face's own normal."""
    normals, _ = triangle_normals(tris)
    return Tessellation(tris, np.repeat(normals[:, None], 3, axis=1))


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


def quad_triangles(q: m.Quad) -> Tessellation:
    n = _unit(q.normal)
    t = any_perpendicular(n) if q.tangent is None else np.asarray(q.tangent, float)
    t = _unit(t - n * np.dot(t, n))
    b = np.cross(n, t)
    c = np.asarray(q.center, float)
    hw, hh = 0.5 * q.size[0], 0.5 * q.size[1]
    p = [c - hw * t - hh * b, c + hw * t - hh * b, c + hw * t + hh * b, c - hw * t + hh * b]
    tris = np.array([[p[0], p[1], p[2]], [p[0], p[2], p[3]]])
    return _flat(_orient(tris, n))


def sphere_triangles(s: m.Sphere) -> Tessellation:
    ico = trimesh.creation.icosphere(subdivisions=SPHERE_SUBDIVISIONS, radius=1.0)
    unit = np.asarray(ico.vertices, float)
    unit /= np.linalg.norm(unit, axis=1, keepdims=True)
    faces = np.asarray(ico.faces)
    # Corners lie on the sphere, so the barycentric mix of their radial normals is the
    # radius through the shading point: interpolation gives the exact normal of the sphere.
    return Tessellation((unit * s.radius + np.asarray(s.center, float))[faces], unit[faces])


def box_triangles(lo, hi) -> Tessellation:
    box = trimesh.creation.box(bounds=np.array([lo, hi], dtype=float))
    return _flat(np.asarray(box.vertices, float)[np.asarray(box.faces)])


def _read_mesh(path: Path, source: str, key: str) -> tuple[np.ndarray, np.ndarray | None]:
    """Corners (T, 3, 3) of every triangle of a mesh file and the file's own vertex normals
    at them (T, 3, 3), or None where the file has none.

    Read unprocessed and one geometry at a time: trimesh keeps a file's normals only in the
    cache of the mesh it loaded, which merging, concatenating or moving that mesh clears."""
    try:
        loaded = trimesh.load(path, force="scene", process=False)
    except Exception as err:  # trimesh raises many kinds; all mean "cannot read this mesh"
        raise SceneError(source, f"{key}.file", f"cannot read mesh {path}: {err}") from None
    tris, normals = [], []
    for node in loaded.graph.nodes_geometry:
        matrix, name = loaded.graph[node]
        mesh = loaded.geometry[name]
        if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
            continue
        faces = np.asarray(mesh.faces)
        # trimesh's own test for "the file gave vertex normals" (its exporters use it too).
        has_normals = "vertex_normals" in mesh._cache
        vertex_normals = np.asarray(mesh.vertex_normals, float) if has_normals else None
        vertices = trimesh.transform_points(np.asarray(mesh.vertices, float), matrix)
        tris.append(vertices[faces])
        normals.append(None if vertex_normals is None
                       else transform_normals(vertex_normals, matrix)[faces])
    if not tris:
        raise SceneError(source, f"{key}.file", f"mesh {path} has no triangles")
    corners = np.concatenate(tris)
    if any(n is None for n in normals):
        return corners, None
    return corners, np.concatenate(normals)


def transform_normals(normals: np.ndarray, matrix: np.ndarray) -> np.ndarray:
    """Unit normals (N, 3) carried by the affine `matrix` (4, 4): by the inverse transpose of
    its linear part, so they stay perpendicular to the moved surface under any scale."""
    moved = normals @ np.linalg.inv(np.asarray(matrix, float)[:3, :3])
    length = np.linalg.norm(moved, axis=1, keepdims=True)
    return np.divide(moved, length, out=np.zeros_like(moved), where=length > 0)


def mesh_triangles(shape: m.MeshShape, base_dir: Path, *, closed: bool, source: str,
                   key: str) -> Tessellation:
    path = base_dir / shape.file
    corners, file_normals = _read_mesh(path, source, key)
    if not np.all(np.isfinite(corners)):
        raise SceneError(source, f"{key}.file", f"mesh {path} has non-finite vertices")
    # Merged, so that the watertight test and the winding repair see shared edges; faces
    # keep their order, and each face its corners' order unless its winding is flipped.
    mesh = trimesh.Trimesh(vertices=corners.reshape(-1, 3),
                           faces=np.arange(corners.size // 3).reshape(-1, 3), process=True)
    if closed:
        if not mesh.is_watertight:
            raise SceneError(source, f"{key}.interior",
                             f"mesh {path} is not watertight, so it cannot hold a medium")
        before = np.asarray(mesh.faces).copy()
        mesh.fix_normals()
        if file_normals is not None:
            file_normals = _follow_winding(file_normals, before, np.asarray(mesh.faces))
    normals = (file_normals if file_normals is not None
               else np.asarray(mesh.vertex_normals, float)[np.asarray(mesh.faces)])
    rot = trimesh.transformations.euler_matrix(*np.radians(shape.rotate), axes="sxyz")
    matrix = trimesh.transformations.translation_matrix(shape.translate) @ rot
    matrix = matrix @ np.diag([*shape.scale, 1.0])
    mesh.apply_transform(matrix)
    tris = np.asarray(mesh.vertices, float)[np.asarray(mesh.faces)]
    if not np.all(np.isfinite(tris)):
        raise SceneError(source, f"{key}.file", f"mesh {path} has non-finite vertices")
    normals = transform_normals(normals.reshape(-1, 3), matrix).reshape(-1, 3, 3)
    return Tessellation(tris, _outside(tris, normals))


def _follow_winding(corner_values: np.ndarray, before: np.ndarray,
                    after: np.ndarray) -> np.ndarray:
    """Per-corner values (T, 3, ...) of faces `before` (T, 3), reordered as the same faces'
    corners are in `after` (T, 3) (a winding repair permutes corners within a face)."""
    order = np.argmax(before[:, None, :] == after[:, :, None], axis=2)
    return np.take_along_axis(corner_values, order[..., None], axis=1)


def _outside(tris: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """Corner normals (T, 3, 3) turned, a triangle at a time, to its geometric normal's side
    (a file may give them the other way round from its winding), unit; a corner without a
    usable normal (zero, or not finite) takes the face's own."""
    face, _ = triangle_normals(tris)
    normals = np.where(np.isfinite(normals), normals, 0.0)
    length = np.linalg.norm(normals, axis=2, keepdims=True)
    normals = np.where(length > 0, normals / np.where(length > 0, length, 1.0), face[:, None])
    back = np.einsum("tc,tc->t", normals.sum(axis=1), face) < 0
    normals[back] *= -1.0
    return normals


def _orient(tris: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """Flip triangle winding so that the geometric normal points along `normal`."""
    ng = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])
    flip = ng @ normal < 0
    tris = tris.copy()
    tris[flip] = tris[flip][:, ::-1]
    return tris


def triangulate(shape: m.Shape, base_dir: Path, *, source: str, key: str) -> Tessellation:
    """Triangles of one shape with their corner normals (`Tessellation`)."""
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


def interpolate_normals(tris: np.ndarray, corner_normals: np.ndarray, face_normals: np.ndarray,
                        points: np.ndarray) -> np.ndarray:
    """Unit shading normals (N, 3) at `points` (N, 3) on triangles `tris` (N, 3, 3): the
    corner normals (N, 3, 3) mixed by the points' barycentric weights, normalised.

    The weights are clipped to the triangle (a hit a float32 rounding outside an edge
    takes that edge's normal); where the three corners agree (a flat triangle) their
    normal is taken as it is, so a flat surface shades with its geometric normal bit for
    bit. Where the result is not on the side of the geometric normal
    `face_normals` (N, 3) (a file's normals at odds with its surface, or cancelling), the
    geometric normal is the shading normal, so shading never turns a surface's sides round.
    Mirrored by `shoot/kernels._shading_normal` and passes/surface_shade.glsl.
    """
    a = tris[:, 0]
    e1, e2, v = tris[:, 1] - a, tris[:, 2] - a, points - a
    d00 = np.einsum("nc,nc->n", e1, e1)
    d01 = np.einsum("nc,nc->n", e1, e2)
    d11 = np.einsum("nc,nc->n", e2, e2)
    d20 = np.einsum("nc,nc->n", v, e1)
    d21 = np.einsum("nc,nc->n", v, e2)
    denom = d00 * d11 - d01 * d01  # |e1 × e2|² > 0: degenerate triangles were dropped
    w1 = np.maximum((d11 * d20 - d01 * d21) / denom, 0.0)
    w2 = np.maximum((d00 * d21 - d01 * d20) / denom, 0.0)
    w0 = np.maximum(1.0 - w1 - w2, 0.0)
    mixed = np.einsum("nk,nkc->nc", np.stack([w0, w1, w2], axis=1), corner_normals)
    length = np.linalg.norm(mixed, axis=1)
    usable = np.einsum("nc,nc->n", mixed, face_normals) > 0
    mixed = mixed / np.where(usable, length, 1.0)[:, None]
    flat = np.all(corner_normals == corner_normals[:, :1], axis=(1, 2))
    mixed[flat] = corner_normals[flat, 0]
    usable = np.einsum("nc,nc->n", mixed, face_normals) > 0
    return np.where(usable[:, None], mixed, face_normals)


def is_closed(tris: np.ndarray) -> bool:
    """Whether triangles (T, 3, 3) form a watertight surface (every edge shared twice)."""
    faces = np.arange(3 * len(tris)).reshape(-1, 3)
    return bool(trimesh.Trimesh(vertices=tris.reshape(-1, 3), faces=faces, process=True)
                .is_watertight)
