"""Grid media: delta tracking against ray marching, a constant grid against the equivalent
homogeneous medium, the density lookup, and strict loading of density grids."""

from __future__ import annotations

import numpy as np
import pytest

from beamviz.errors import SceneError
from beamviz.render import Renderer
from beamviz.render_cpu import CpuBackend
from beamviz.scene.density import trilinear
from beamviz.scene.load import scene_from_dict
from beamviz.scene.prepare import prepare
from beamviz.shoot.lights import sample_emission
from beamviz.shoot.rng import STREAM_PATHS, pass_key, pass_rng
from beamviz.shoot.shooter import shoot_pass
from beamviz.shoot.tracking import delta_track, march_optical_depth, march_step
from tests.hetero_scenes import BASE, constant_grid_scene, homogeneous_scene, smoke_scene


def test_trilinear_matches_voxel_centres_and_clamps_at_the_faces():
    rng = np.random.default_rng(1)
    grid = rng.random((4, 5, 6)).astype(np.float32)
    lo, hi = np.zeros(3), np.array([4.0, 5.0, 6.0])
    centres = np.array([[1.5, 2.5, 3.5], [0.5, 0.5, 0.5]])
    np.testing.assert_allclose(trilinear(grid, lo, hi, centres),
                               [grid[1, 2, 3], grid[0, 0, 0]], rtol=1e-6)
    mid = trilinear(grid, lo, hi, np.array([[2.0, 2.5, 3.5]]))[0]
    assert mid == pytest.approx(0.5 * (grid[1, 2, 3] + grid[2, 2, 3]), rel=1e-6)
    face = trilinear(grid, lo, hi, np.array([[0.1, 0.5, 0.5]]))[0]
    assert face == pytest.approx(grid[0, 0, 0], rel=1e-6)
    assert trilinear(grid, lo, hi, np.array([[-0.1, 1.0, 1.0]]))[0] == 0.0


def test_delta_tracking_transmittance_matches_ray_marching(tmp_path):
    prepared = prepare(smoke_scene(tmp_path))
    media = prepared.media
    rng = np.random.default_rng(5)
    rays, trials = 12, 4000
    origins = rng.uniform([-1, 0, -1], [1, 2, 1], size=(rays, 3))
    dirs = rng.normal(size=(rays, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    length = np.full(rays, 0.8)
    marched = np.exp(-march_optical_depth(media, origins, dirs, np.zeros(rays), length,
                                          step=march_step(media, 0.05)))
    o = np.repeat(origins, trials, axis=0)
    d = np.repeat(dirs, trials, axis=0)
    hit = delta_track(media, np.zeros(len(o), int), o, d, np.repeat(length, trials), 5)
    survived = np.isinf(hit).reshape(rays, trials).mean(axis=1)
    std = np.sqrt(marched * (1 - marched) / trials)
    assert np.all(np.abs(survived - marched) < 4 * std + 1e-3), (survived, marched)
    assert marched.min() < 0.7  # the rays really cross smoke


def test_the_shooter_tracks_each_path_in_its_own_stream(tmp_path):
    """The step kernel's collisions in grid media are delta_track's for the same pass key,
    path and step: the first beams of smoke lit from inside end where delta_track puts each
    path's collision (or at the surface), on one thread or two, whatever ran before."""
    prepared = prepare(smoke_scene(tmp_path))
    n = 3000
    emission = sample_emission(prepared.lights, pass_rng(prepared.settings.seed, 2), n)
    for threads in (1, 2):
        beams = shoot_pass(prepared, 2, n, threads=threads).beams
        first = beams.data[beams["bounce"] == 0]
        first = first[np.isin(first["path"], np.flatnonzero(emission.medium == 0))]
        first = first[np.unique(first["path"], return_index=True)[1]]  # each path's first
        key = pass_key(prepared.settings.seed, 2, STREAM_PATHS)
        tracked = delta_track(prepared.media, first["medium"], first["origin"],
                              first["direction"], np.full(len(first), np.inf), key,
                              paths=first["path"], step=0)
        collided = tracked <= first["length"]
        assert len(first) > n // 2 and 0.2 < collided.mean() < 0.95
        np.testing.assert_array_equal(first["length"][collided], tracked[collided])


def test_constant_grid_renders_like_the_homogeneous_medium(tmp_path):
    # Long beams (homogeneous) and delta-tracked short beams (grid) estimate the same
    # radiance with different noise. The passes are independent, so each 4×4-pixel block's
    # standard error comes from the spread of its per-pass values; every block difference
    # must lie within 4.5 combined standard errors (a two-sided p of 7e-6 per block, 1e-3
    # over the 108 block-channels by Šidák), and the means within 4 overall.
    passes = 24
    stats = []
    for make in (homogeneous_scene, constant_grid_scene):
        prepared = prepare(make(tmp_path, beams_per_pass=6000))
        renderer = Renderer(prepared, CpuBackend(prepared))
        per_pass = np.stack([renderer.run_pass(i) for i in range(1, passes + 1)])
        blocks = per_pass.reshape(passes, 6, 4, 6, 4, 3).mean(axis=(2, 4))
        stats.append((blocks.mean(axis=0), blocks.std(axis=0, ddof=1) / np.sqrt(passes),
                      per_pass.mean(axis=(1, 2, 3))))
    (hom, hom_se, hom_total), (grid, grid_se, grid_total) = stats
    lit = hom > 0.02 * hom.max()
    z = (grid - hom)[lit] / np.sqrt(hom_se**2 + grid_se**2)[lit]
    assert lit.sum() > 50 and np.abs(z).max() < 4.5, np.abs(z).max()
    total_se = np.sqrt(hom_total.var(ddof=1) / passes + grid_total.var(ddof=1) / passes)
    assert abs(grid_total.mean() - hom_total.mean()) < 4 * total_se
    assert np.all(grid_se[lit] < 0.05 * grid[lit])  # the power to see a 5 % error per block


def test_grid_energy_ledger_balances(tmp_path):
    prepared = prepare(smoke_scene(tmp_path, max_bounces=20))
    shot = shoot_pass(prepared, 1)
    np.testing.assert_allclose(shot.ledger.accounted(), shot.ledger.emitted, rtol=1e-10)
    assert len(shot.beams) > 3000  # short beams: several per path


def _grid_dict(**medium):
    import copy
    data = copy.deepcopy(BASE)
    data["medium"][0].update(type="grid", **medium)
    return data


@pytest.mark.parametrize(("medium", "key", "phrase"), [
    ({"noise": {}, "sigma_a": [0.1, 0.1, 0.1]}, "medium[0].sigma_s", "grey extinction"),
    ({}, "medium[0].file", "exactly one density source"),
    ({"file": "missing.npy"}, "medium[0].file", "not found"),
    ({"file": "../outside.npy"}, "medium[0].file", "outside"),
    ({"file": "grid.txt"}, "medium[0].file", ".npy"),
    ({"noise": {"resolution": [1024, 1024, 64]}}, "medium[0].noise.resolution", "voxels"),
])
def test_grid_loading_errors(tmp_path, medium, key, phrase):
    with pytest.raises(SceneError) as err:
        scene_from_dict(_grid_dict(**medium), base_dir=tmp_path)
    assert err.value.key == key and phrase in err.value.problem, str(err.value)


@pytest.mark.parametrize(("array", "phrase"), [
    (np.ones((4, 4)), "3D"),
    (np.full((2, 2, 2), -1.0), "≥ 0"),
    (np.full((2, 2, 2), np.nan), "finite"),
    (np.ones((2, 2, 2), np.int32), "float"),
    (np.array([[[{"a": 1}]]], dtype=object), "not a .npy"),
])
def test_density_files_are_checked_without_pickle(tmp_path, array, phrase):
    np.save(tmp_path / "d.npy", array, allow_pickle=True)
    with pytest.raises(SceneError) as err:
        scene_from_dict(_grid_dict(file="d.npy"), base_dir=tmp_path)
    assert phrase in err.value.problem, str(err.value)


def test_light_maps_stop_refining_at_the_film(tmp_path):
    """Their texels shrink with the radius down to max_texels across, so memory and time per
    pass stay flat over thousands of passes; above the cap nothing changes."""
    from beamviz.hetero.light_maps import build_light_maps

    prepared = prepare(smoke_scene(tmp_path))
    media, lights = prepared.media, prepared.lights

    def maps(shrink, cap):
        return build_light_maps(media, lights, base=8, slices=8, shrink=shrink,
                                rng=np.random.default_rng(1), max_texels=cap)

    capped = maps(0.01, 24)  # 800 texels across without the cap
    assert all(m.tau.shape[1:] == (24, 24) for m in capped)
    for free, bounded in zip(maps(0.5, None), maps(0.5, 24), strict=True):
        np.testing.assert_array_equal(free.tau, bounded.tau)  # 16 < 24: untouched
