"""Shading normals (beamviz/scene/geometry.py, docs/estimators.md "Shading normals"): the
corner normals each shape gets, their interpolation, and the direct light and the light
paths that use them, against the exact sphere's closed form."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import trimesh
from scipy.spatial import cKDTree

from beamviz.render_cpu import trace_camera
from beamviz.scene import geometry
from beamviz.scene.load import scene_from_dict
from beamviz.scene.prepare import prepare
from beamviz.shoot.shooter import shoot_pass
from tests import smooth_sphere

# Largest error of the direct light, in units of the cosine (of ρE/π). Measured: 2e-8 for
# the analytic sphere and for the UV sphere with the file's radial normals (float32 hits),
# 9e-4 with trimesh's normals (angle-weighted means of the facets' normals, a little off
# the radius), 0.034 and 0.040 with flat facets (the shading before).
TOLERANCE = {"sphere": 1e-6, "mesh_normals": 1e-6, "mesh": 2e-3}
FLAT_AT_LEAST = 0.02


def _points_on(tris: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    u = rng.random((len(tris), 2))
    flip = u.sum(axis=1) > 1
    u[flip] = 1 - u[flip]
    return tris[:, 0] + u[:, :1] * (tris[:, 1] - tris[:, 0]) + u[:, 1:] * (tris[:, 2] - tris[:, 0])


def test_analytic_sphere_interpolates_to_its_exact_normal(tmp_path):
    prepared = prepare(smooth_sphere.scene(tmp_path, "sphere"))
    tri = np.arange(len(prepared.triangles))
    points = _points_on(prepared.triangles, np.random.default_rng(1))
    exact = points - smooth_sphere.CENTER
    exact /= np.linalg.norm(exact, axis=1, keepdims=True)
    np.testing.assert_allclose(prepared.shading_normal(tri, points), exact, atol=1e-12)


def test_quad_and_box_keep_their_face_normals():
    scene = scene_from_dict({
        "film": {"width": 8, "height": 8},
        "camera": {"position": [0, 1, 4], "look_at": [0, 0, 0]},
        "light": [{"type": "point", "position": [0, 2, 0], "power": [1, 1, 1]}],
        "shape": [{"type": "quad", "center": [0, 0, 0], "normal": [0.2, 1, 0.1],
                   "size": [2, 2]},
                  {"type": "box", "min": [-0.3, 0.1, -0.3], "max": [0.3, 0.5, 0.2]}],
    })
    prepared = prepare(scene)
    points = _points_on(prepared.triangles, np.random.default_rng(2))
    shading = prepared.shading_normal(np.arange(len(points)), points)
    assert np.array_equal(shading, prepared.triangle_normal)  # bit for bit


def test_mesh_normals_come_from_the_file_and_follow_its_transform(tmp_path):
    """OBJ and PLY normals, moved by a rotation and a non-uniform scale (inverse transpose),
    not trimesh's: the file's are radial, which trimesh's face-weighted ones are not."""
    mesh = trimesh.creation.icosphere(subdivisions=2)
    bumpy = mesh.vertices * (1 + 0.1 * np.sin(5 * mesh.vertices[:, :1]))
    radial = mesh.vertices / np.linalg.norm(mesh.vertices, axis=1, keepdims=True)
    with_normals = trimesh.Trimesh(bumpy, mesh.faces, vertex_normals=radial, process=False)
    with_normals.export(tmp_path / "bumpy.obj", include_normals=True)
    with_normals.export(tmp_path / "bumpy.ply", vertex_normal=True)
    rotate, scale = (20.0, -35.0, 10.0), (1.5, 0.7, 1.0)
    matrix = trimesh.transformations.euler_matrix(*np.radians(rotate), axes="sxyz")
    matrix = matrix @ np.diag([*scale, 1.0])
    for name in ("bumpy.obj", "bumpy.ply"):
        shape = {"type": "mesh", "file": name, "rotate": list(rotate), "scale": list(scale)}
        tess = geometry.triangulate(scene_from_dict({
            "film": {"width": 8, "height": 8},
            "camera": {"position": [0, 0, 5], "look_at": [0, 0, 0]},
            "light": [{"type": "point", "position": [0, 3, 0], "power": [1, 1, 1]}],
            "shape": [shape]}, base_dir=tmp_path).shapes[0], tmp_path, source="t", key="k")
        # Each moved corner's expected normal: its file vertex's, by the inverse transpose.
        moved = trimesh.transform_points(bumpy, matrix)
        _, index = cKDTree(moved).query(tess.triangles.reshape(-1, 3))
        expected = geometry.transform_normals(radial, matrix)[index].reshape(-1, 3, 3)
        np.testing.assert_allclose(tess.normals, expected, atol=1e-5, err_msg=name)
        smooth = trimesh.Trimesh(bumpy, mesh.faces).vertex_normals
        assert np.abs(smooth - radial).max() > 0.1  # the test tells the two apart


def test_mesh_without_normals_gets_trimesh_smooth_normals(tmp_path):
    prepared = prepare(smooth_sphere.scene(tmp_path, "mesh"))
    mesh = trimesh.load(tmp_path / "uv_sphere.obj", force="mesh")
    _, index = cKDTree(mesh.vertices).query(prepared.triangles.reshape(-1, 3))
    expected = mesh.vertex_normals[index].reshape(-1, 3, 3)
    np.testing.assert_allclose(prepared.vertex_normal, expected, atol=1e-12)


def test_shading_normal_never_turns_the_side():
    """Corner normals against the surface (reversed, tangent, zero, cancelling): the
    shading normal is still a unit vector on the geometric normal's side."""
    rng = np.random.default_rng(3)
    tris = rng.normal(size=(4000, 3, 3))
    face, _ = geometry.triangle_normals(tris)
    corners = rng.normal(size=(4000, 3, 3))
    corners[:1000] = -face[:1000, None] + 0.3 * corners[:1000]   # reversed
    corners[1000:2000, 0] = np.cross(face[1000:2000], corners[1000:2000, 1])  # tangent
    corners[2000:2500] = 0.0                                      # zero
    corners[2500:3000, 1] = -corners[2500:3000, 0]                # cancelling
    corners /= np.maximum(np.linalg.norm(corners, axis=2, keepdims=True), 1e-300)
    points = _points_on(tris, rng)
    for sample in (points, points + 0.5 * (points - tris[:, 0])):  # also off the triangle
        n = geometry.interpolate_normals(tris, corners, face, sample)
        assert np.all(np.einsum("nc,nc->n", n, face) > 0)
        np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-12)


@pytest.mark.parametrize("shape", ["sphere", "mesh_normals", "mesh"])
def test_tessellated_sphere_is_shaded_like_the_sphere(tmp_path, shape):
    """Direct light on the CPU against the exact sphere's closed form; the same sphere with
    its facets' normals (the shading before) fails the same bound."""
    prepared = prepare(smooth_sphere.scene(tmp_path, shape))
    error = _direct_error(prepared)
    assert error < TOLERANCE[shape], error
    flat = replace(prepared, vertex_normal=np.repeat(prepared.triangle_normal[:, None], 3,
                                                     axis=1))
    assert _direct_error(flat) > FLAT_AT_LEAST


def _direct_error(prepared) -> float:
    frame = trace_camera(prepared, (0.0, 0.0))
    seen = np.isfinite(frame.walk.end_t)
    points = prepared.camera.position + frame.directions[seen] * frame.walk.end_t[seen, None]
    exact, keep = smooth_sphere.closed_form(points, frame.directions[seen])
    assert keep.sum() > 300
    got = frame.surface[seen][keep]
    # In units of the cosine: the radiance of a point facing the light is 1.
    return float(np.max(np.abs(got - exact[keep])
                        / (smooth_sphere.ALBEDO / np.pi * smooth_sphere.IRRADIANCE)))


def test_light_paths_bounce_off_the_shading_normal_without_leaking(tmp_path):
    """Veach's adjoint bounce on a smooth closed sphere lit from outside. After one bounce
    (max_bounces = 0: the paths are then cut, so `truncated` is the reflected flux) the
    reflected flux is the albedo times the flux that hit, up to the few tenths of a per cent
    the shading-normal ratios move it by, and the books balance. With one more bounce no
    path meets the sphere again: a bounce leaves from the geometric surface, and a direction
    the shading hemisphere allows but the geometric one does not is absorbed, so no path
    gets inside the convex sphere (one that did would hit it from within)."""
    prepared = prepare(smooth_sphere.scene(tmp_path, "mesh", aperture_radius=0.62))
    lit = np.maximum(prepared.triangle_normal @ smooth_sphere.TO_LIGHT, 0.0)
    _, area = geometry.triangle_normals(prepared.triangles)
    hitting = smooth_sphere.IRRADIANCE * np.sum(lit * area)  # E × the projected area
    for bounces in (0, 1):
        settings = replace(prepared.scene.render, max_bounces=bounces, beams_per_pass=20000)
        shot = shoot_pass(replace(prepared, scene=replace(prepared.scene, render=settings)), 1)
        ledger = shot.ledger
        np.testing.assert_allclose(ledger.accounted(), ledger.emitted, rtol=1e-12)
        if bounces == 0:
            np.testing.assert_allclose(ledger.truncated / hitting, smooth_sphere.ALBEDO,
                                       rtol=0.01)
        else:
            assert np.all(ledger.truncated == 0)
