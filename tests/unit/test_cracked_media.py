"""Light paths that leave their medium through a crack in the geometry: no boundary hit is
recorded, so the path's medium id is stale. Such a path must stop being tracked in that
medium at the medium's bounds (no runaway delta tracking, no beams outside the medium) and
go on in whatever medium is past them, with its energy booked where it goes.

The independent answer is the closed form of a pure absorber: a photon leaves the medium
with probability mean over directions of e^{-σt ℓ(ω)}, ℓ the chord from the light to the
medium's boundary, whether or not one face of that boundary is missing.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from beamviz.raycast import RayEngine
from beamviz.scene import geometry
from beamviz.scene.load import scene_from_dict
from beamviz.scene.prepare import VACUUM, prepare
from beamviz.shoot.shooter import shoot_pass
from beamviz.shoot.tracking import delta_track
from tests.analytic import fibonacci_sphere

LO, HI = np.array([-1.0, 0.0, -1.0]), np.array([1.0, 2.0, 1.0])
LIGHT = np.array([0.2, 0.7, -0.1])
SIGMA = 0.6
PATHS = 40000


def _leave_probability() -> float:
    dirs = fibonacci_sphere(400000)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.maximum((LO - LIGHT) / dirs, (HI - LIGHT) / dirs)
    return float(np.mean(np.exp(-SIGMA * np.nanmin(t, axis=1))))


def _scene(folder, medium: dict, shapes: list[dict]):
    data = {
        "film": {"width": 8, "height": 8},
        "camera": {"position": [0.0, 1.0, 5.0], "look_at": [0.0, 1.0, 0.0], "fov": 40},
        "render": {"beams_per_pass": PATHS, "radius": 0.05, "max_bounces": 3, "seed": 9},
        "light": [{"type": "point", "position": LIGHT.tolist(), "power": [10.0] * 3}],
        "medium": [{"name": "m", **medium}],
        "shape": shapes,
    }
    return scene_from_dict(data, base_dir=folder)


def _ceiling(albedo: float) -> dict:
    """A diffuse quad above the medium, where light through a crack in its top lands."""
    return {"type": "quad", "center": [0.0, 3.0, 0.0], "normal": [0.0, -1.0, 0.0],
            "size": [8.0, 8.0], "material": {"type": "diffuse", "albedo": [albedo] * 3}}


def _without_top(prepared):
    """The prepared scene with the triangles on the medium's top face (y = HI) removed from
    the ray engine: a crack the size of a face in an otherwise closed boundary."""
    top = np.all(np.abs(prepared.triangles[:, :, 1] - HI[1]) < 1e-9, axis=1)
    top &= np.all(np.abs(prepared.triangles[:, :, [0, 2]]) <= 1.0 + 1e-9, axis=(1, 2))
    keep = ~top
    assert top.sum() == 2
    return replace(prepared, triangles=prepared.triangles[keep],
                   triangle_normal=prepared.triangle_normal[keep],
                   vertex_normal=prepared.vertex_normal[keep],
                   triangle_surface=prepared.triangle_surface[keep],
                   engine=RayEngine(prepared.triangles[keep]))


def _check_leaving(shot):
    ledger = shot.ledger
    np.testing.assert_allclose(ledger.accounted(), ledger.emitted, rtol=1e-10)
    left = (ledger.escaped + ledger.absorbed_surface)[0] / ledger.emitted[0]
    expected = _leave_probability()
    std = np.sqrt(expected * (1 - expected) / PATHS)
    assert abs(left - expected) < 4 * std, (left, expected, std)
    assert shot.counters["Shooter/paths leaked through cracks"] > 0.02 * PATHS  # the crack is used


def test_delta_tracking_outside_the_grid_stops_at_once(tmp_path):
    np.save(tmp_path / "ones.npy", np.ones((4, 4, 4), np.float32))
    box = {"min": LO.tolist(), "max": HI.tolist()}
    prepared = prepare(_scene(tmp_path, {"type": "grid", "file": "ones.npy", "box": box,
                                         "sigma_a": [SIGMA] * 3, "sigma_s": [0.0] * 3}, []))
    rng = np.random.default_rng(3)
    n = 2000
    # Outside the box heading away, or sitting above it, with no surface ahead (tmax = inf).
    origins = np.where(rng.random((n, 1)) < 0.5, [0.0, 2.5, 0.0], [3.0, 1.0, 0.0])
    dirs = rng.normal(size=(n, 3))
    dirs[:, 1] = np.abs(dirs[:, 1])
    dirs[origins[:, 0] > 0, 0] = np.abs(dirs[origins[:, 0] > 0, 0])
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    tally: dict[str, int] = {}
    out = delta_track(prepared.media, np.zeros(n, int), origins, dirs, np.full(n, np.inf),
                      3, tally=tally)
    assert np.all(np.isinf(out))
    assert tally == {"tentative": 0, "outside": n}
    # From inside with no surface ahead: collisions only inside the box, survival e^{-σt ℓ}.
    origins = np.broadcast_to(LIGHT, (n, 3))
    dirs = np.broadcast_to([0.0, 1.0, 0.0], (n, 3))
    tally = {}
    out = delta_track(prepared.media, np.zeros(n, int), origins, dirs, np.full(n, np.inf),
                      4, tally=tally)
    survived = np.isinf(out).mean()
    expected = np.exp(-SIGMA * (HI[1] - LIGHT[1]))
    assert abs(survived - expected) < 4 * np.sqrt(expected * (1 - expected) / n)
    assert np.all(out[np.isfinite(out)] < HI[1] - LIGHT[1])
    # Unit density: the first tentative collision is accepted, or lies past the box.
    assert tally == {"tentative": n, "outside": 0}


def test_grid_path_through_a_crack_stops_tracking_at_the_box(tmp_path):
    np.save(tmp_path / "ones.npy", np.ones((4, 4, 4), np.float32))
    box = {"min": LO.tolist(), "max": HI.tolist()}
    prepared = _without_top(prepare(_scene(
        tmp_path, {"type": "grid", "file": "ones.npy", "box": box, "sigma_a": [SIGMA] * 3,
                   "sigma_s": [0.0] * 3}, [_ceiling(0.0)])))
    shot = shoot_pass(prepared, 1)
    _check_leaving(shot)
    # About σt ℓ + 1 tentative collisions per path (ℓ ≤ 2.2 m): a path tracked on past the
    # box with its stale id would draw MAX_TENTATIVE = 100 000 by itself.
    assert shot.counters["Delta tracking/tentative collisions"] < 4 * PATHS


def _cube_obj(folder) -> str:
    tris = geometry.box_triangles(LO, HI).triangles
    lines = [f"v {x} {y} {z}" for x, y, z in tris.reshape(-1, 3)]
    lines += [f"f {3 * i + 1} {3 * i + 2} {3 * i + 3}" for i in range(len(tris))]
    (folder / "cube.obj").write_text("\n".join(lines) + "\n")
    return "cube.obj"


def _open_cube_scene(folder, sigma_s: float, ceiling_albedo: float):
    """A medium filling a watertight cube mesh (the loader refuses an open one), whose top
    is then removed from the ray engine (_without_top)."""
    medium = {"type": "homogeneous", "sigma_a": [SIGMA] * 3, "sigma_s": [sigma_s] * 3}
    cube = {"type": "mesh", "file": _cube_obj(folder), "interior": "m",
            "material": {"type": "null"}}
    return _without_top(prepare(_scene(folder, medium, [cube, _ceiling(ceiling_albedo)])))


def test_homogeneous_path_through_a_crack_leaves_the_medium(tmp_path):
    prepared = _open_cube_scene(tmp_path, sigma_s=0.0, ceiling_albedo=0.0)
    _check_leaving(shoot_pass(prepared, 1))


def test_no_beams_are_stored_past_a_crack(tmp_path):
    prepared = _open_cube_scene(tmp_path, sigma_s=0.5, ceiling_albedo=0.8)
    shot = shoot_pass(prepared, 1, 5000)
    beams = shot.beams
    assert len(beams) > 5000
    end = beams["origin"] + beams["direction"] * beams["length"][:, None]
    tol = 1.001 * prepared.ray_epsilon  # the bounds' slack (shooter), ~1e-4 m here
    for p in (beams["origin"], end):
        assert np.all((p >= LO - tol) & (p <= HI + tol)), np.abs(p).max()
    np.testing.assert_allclose(shot.ledger.accounted(), shot.ledger.emitted, rtol=1e-10)
    assert shot.counters["Shooter/paths leaked through cracks"] > 0
    assert np.all(beams["medium"] != VACUUM)
