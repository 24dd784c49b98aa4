"""Shading normals (beamviz/scene/geometry.py, docs/estimators.md "Shading normals"): the
corner normals each shape gets, their interpolation, and the direct light and the light
paths that use them, against the exact sphere's closed form."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import trimesh
from scipy.spatial import cKDTree

from beamviz.accuracy.mitsuba_scene import convert
from beamviz.accuracy.mitsuba_xml import write_xml
from beamviz.camera_trace import trace_camera
from beamviz.scene import geometry
from beamviz.scene.load import scene_from_dict
from beamviz.scene.mitsuba_import import import_scene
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


def test_a_repaired_winding_keeps_each_corner_its_own_normal(tmp_path):
    """A closed mesh wound inside out, holding a medium: trimesh turns its faces round
    (fix_normals), and each corner keeps the normal the file gave its vertex."""
    mesh = trimesh.creation.icosphere(subdivisions=1)
    bumpy = mesh.vertices * (1 + 0.2 * np.sin(3 * mesh.vertices[:, 1:2]))
    radial = mesh.vertices / np.linalg.norm(mesh.vertices, axis=1, keepdims=True)
    inside_out = trimesh.Trimesh(bumpy, mesh.faces[:, ::-1], vertex_normals=radial,
                                 process=False)
    inside_out.export(tmp_path / "inside_out.obj", include_normals=True)
    prepared = prepare(scene_from_dict({
        "film": {"width": 8, "height": 8},
        "camera": {"position": [0, 0, 5], "look_at": [0, 0, 0]},
        "light": [{"type": "point", "position": [0, 3, 0], "power": [1, 1, 1]}],
        "medium": [{"name": "fog", "type": "homogeneous", "sigma_a": [0.1] * 3,
                    "sigma_s": [0.1] * 3}],
        "shape": [{"type": "mesh", "file": "inside_out.obj", "interior": "fog",
                   "material": {"type": "null"}}]}, base_dir=tmp_path))
    outward = np.einsum("tc,tc->t", prepared.triangle_normal,
                        prepared.triangles.mean(axis=1))
    assert np.all(outward > 0)  # the winding was repaired
    _, index = cKDTree(bumpy).query(prepared.triangles.reshape(-1, 3))
    np.testing.assert_allclose(prepared.vertex_normal, radial[index].reshape(-1, 3, 3),
                               atol=1e-6)


def test_mesh_without_normals_gets_trimesh_smooth_normals(tmp_path):
    prepared = prepare(smooth_sphere.scene(tmp_path, "mesh"))
    mesh = trimesh.load(tmp_path / "uv_sphere40.obj", force="mesh")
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


def _shoot(prepared, max_bounces: int, paths: int = 20000):
    settings = replace(prepared.scene.render, max_bounces=max_bounces, beams_per_pass=paths)
    return shoot_pass(replace(prepared, scene=replace(prepared.scene, render=settings)), 1)


def test_light_paths_bounce_off_the_shading_normal_with_the_albedo(tmp_path):
    """Veach's adjoint bounce on a smooth sphere lit from outside: after one bounce
    (max_bounces = 0: the paths are then cut, so `truncated` is the reflected flux) the
    reflected flux is the albedo times the flux that hit, up to the few tenths of a per cent
    the shading-normal ratios move it by, and the books balance."""
    prepared = prepare(smooth_sphere.scene(tmp_path, "mesh", aperture_radius=0.62))
    lit = np.maximum(prepared.triangle_normal @ smooth_sphere.TO_LIGHT, 0.0)
    _, area = geometry.triangle_normals(prepared.triangles)
    hitting = smooth_sphere.IRRADIANCE * np.sum(lit * area)  # E × the projected area
    ledger = _shoot(prepared, 0).ledger
    np.testing.assert_allclose(ledger.accounted(), ledger.emitted, rtol=1e-12)
    np.testing.assert_allclose(ledger.truncated / hitting, smooth_sphere.ALBEDO, rtol=0.01)


def test_light_paths_do_not_leak_through_a_coarse_smooth_sphere(tmp_path):
    """An 8 × 8 UV sphere with smooth normals (leaning up to 17° off its facets; 0.7 % of
    the bounces drawn about them point into the surface): a bounce leaves from the
    geometric surface, and a direction the shading hemisphere allows but the geometric one
    does not is absorbed, so after a bounce no path meets the convex sphere again. Either
    guard alone holds (a path sent into its own facet hits it again from below its shading
    hemisphere, and is absorbed there); without both, paths hit it again."""
    prepared = prepare(smooth_sphere.scene(tmp_path, "mesh", aperture_radius=0.62,
                                           segments=8))
    ledger = _shoot(prepared, 1).ledger
    np.testing.assert_allclose(ledger.accounted(), ledger.emitted, rtol=1e-12)
    assert np.all(ledger.escaped > 0)
    assert np.all(ledger.truncated == 0)  # a second hit would be cut, and booked here


def _bulge_square(folder) -> str:
    """A flat 1 m square in the plane z = 1.5 facing −z, as two triangles whose corner
    normals lean out by 35° (a smooth bulge that its flat geometry does not have)."""
    corners = np.array([[-0.5, -0.5], [0.5, -0.5], [0.5, 0.5], [-0.5, 0.5]])
    lean = np.tan(np.radians(35.0)) / np.sqrt(2.0)
    lines = [f"v {x} {y} 1.5" for x, y in corners]
    lines += [f"vn {lean * np.sign(x)} {lean * np.sign(y)} -1" for x, y in corners]
    lines += ["f 1//1 3//3 2//2", "f 1//1 4//4 3//3"]  # wound to face −z
    (folder / "bulge.obj").write_text("\n".join(lines) + "\n")
    return "bulge.obj"


def test_surface_photons_carry_the_light_the_shading_normal_receives(tmp_path):
    """Collimated light (irradiance E) reaches the square only by a mirror, so it arrives as
    surface photons. Their flux per geometric area must be E · cos_s (n_s · ω_l, the
    shading frame's irradiance that direct light would use there), not E · cos_g: binned
    over the square, within 4 standard errors; E alone (the flux without the arrival
    ratio) is off by 12 % (14 standard errors) at the corners."""
    irradiance, paths, cells = 2.0, 300_000, 4
    scene = scene_from_dict({
        "film": {"width": 8, "height": 8},
        "camera": {"position": [0.0, 0.0, 3.5], "look_at": [0.0, 0.0, 1.5]},
        "render": {"beams_per_pass": paths, "max_bounces": 2, "seed": 5},
        "light": [{"type": "directional", "direction": [0.0, -1.0, 0.0],
                   "irradiance": [irradiance] * 3,
                   "aperture": {"center": [0.0, 2.0, 0.0], "radius": 0.75}}],
        "shape": [
            {"type": "quad", "center": [0, 0, 0], "normal": [0, 1, 1], "size": [2.0, 2.5],
             "material": {"type": "mirror"}},  # turns the light from −y to +z
            {"type": "mesh", "file": _bulge_square(tmp_path),
             "material": {"type": "diffuse", "albedo": [0.5, 0.5, 0.5]}},
        ],
    }, base_dir=tmp_path)
    prepared = prepare(scene)
    photons = shoot_pass(prepared, 1, store_surface_photons=True).surface_photons
    on_square = photons["surface"] == 1
    xy = photons["position"][on_square, :2]
    flux = photons["power"][on_square, 0]
    assert on_square.sum() > 0.5 * paths
    edges = np.linspace(-0.5, 0.5, cells + 1)
    index = np.clip(np.searchsorted(edges, xy, side="right") - 1, 0, cells - 1)
    cell = index[:, 0] * cells + index[:, 1]
    got = np.bincount(cell, flux, cells**2) / (1.0 / cells) ** 2
    spread = np.sqrt(np.bincount(cell, flux**2, cells**2)) / (1.0 / cells) ** 2
    # E · the mean of cos_s over each cell, from the interpolated normals on a fine grid.
    fine = (np.arange(64) + 0.5) / 64 - 0.5
    gx, gy = np.meshgrid(fine, fine, indexing="ij")
    points = np.stack([gx.ravel(), gy.ravel(), np.full(gx.size, 1.5)], axis=1)
    _, tri = prepared.engine.intersect(points - [0.0, 0.0, 1.0], np.array([[0.0, 0.0, 1.0]]))
    cos_s = -prepared.shading_normal(tri, points)[:, 2]
    fine_cell = (np.searchsorted(edges, points[:, 0]) - 1) * cells + np.searchsorted(
        edges, points[:, 1]) - 1
    expected = irradiance * np.bincount(fine_cell, cos_s) / np.bincount(fine_cell)
    assert np.all(np.abs(got - expected) < 4 * spread), (got, expected, spread)
    assert np.max(np.abs(irradiance - expected) / spread) > 10  # flat flux fails it


def test_mesh_normals_survive_the_round_trip_through_mitsuba_xml(tmp_path):
    """beamviz → Mitsuba XML (the PLY written with the corner normals) → beamviz: the same
    shading normals, to float32, for the UV sphere whose file normals are radial (trimesh's
    own, were they lost, differ by up to 1e-3)."""
    prepared = prepare(scene_from_dict({
        "film": {"width": 8, "height": 8},
        "camera": {"position": [0, 0, 3], "look_at": [0, 0, 0]},
        "light": [{"type": "point", "position": [1, 2, 2], "power": [10, 10, 10]}],
        "shape": [{"type": "mesh", "rotate": [10, 20, 30], "scale": [1, 0.8, 1.2],
                   "file": smooth_sphere.write_mesh(tmp_path, with_normals=True)}],
    }, base_dir=tmp_path))
    (tmp_path / "out").mkdir()
    xml = write_xml(convert(prepared, allow_mismatch=True), tmp_path / "out" / "scene.xml")
    back = prepare(import_scene(xml, tmp_path / "out" / "back.toml"))
    _, index = cKDTree(back.triangles.reshape(-1, 3)).query(prepared.triangles.reshape(-1, 3))
    np.testing.assert_allclose(back.vertex_normal.reshape(-1, 3)[index],
                               prepared.vertex_normal.reshape(-1, 3), atol=1e-6)
