"""GPU = CPU for Beam×Point 2D: the point splat pass reproduces `estimators.points.bp2d` for
the same photons, and the bp2d GPU backend converges to the analytic single scattering.

Each comparison renders one pass with identical photons, radius and jitter on both backends
and requires a relative RMSE below 1e-3 (float32 in the fragment shader against the float64
reference; rounding at the disc's edge and the occlusion test flips whole contributions of
only a handful of pixels), as tests/gpu/test_beam_pass.py does for the beams. One test
checks the GPU's kernel value on its own, against the formula written out here, so a wrong
normalisation shared by both estimators would still fail.
"""

from __future__ import annotations

import csv
import math
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest

from beamviz.accuracy.metrics import rel_rmse
from beamviz.beams import BeamBatch, PointBatch
from beamviz.output.exr import read_exr
from beamviz.render import Renderer
from beamviz.render_cpu import CpuBackend
from beamviz.render_gpu import GpuBackend
from beamviz.resources import data_folder
from beamviz.scene.load import load_scene, scene_from_dict
from beamviz.scene.prepare import prepare
from beamviz.shoot.shooter import shoot_pass
from tests.analytic import hg, single_scattering_reference, single_scattering_scene
from tests.gpu.matching import TOLERANCE, assert_matches
from tests.scenes import FOG_BOX

JITTER = (0.23, -0.31)
KERNELS = ["box", "epanechnikov"]


def _compare(ctx, prepared, points: PointBatch, radius: float, *, min_lit: int = 20):
    """One pass of `points` on both backends, each less its own image without photons (the
    surface light, whose shadow-map edges differ between them; test_surface_pass.py checks
    those); returns the CPU's medium radiance."""
    cpu = CpuBackend(prepared, estimator="bp2d")
    gpu = GpuBackend(prepared, ctx, estimator="bp2d")
    none = PointBatch.concatenate([])
    try:
        ref, got = (backend.render_pass(BeamBatch.empty(), radius, JITTER, points)
                    - backend.render_pass(BeamBatch.empty(), radius, JITTER, none)
                    for backend in (cpu, gpu))
    finally:
        gpu.close()
    assert_matches(got, ref, min_lit=min_lit)
    return ref


def _scene(data, width=64, height=48, **render):
    scene = scene_from_dict({**data, "render": {**data["render"], **render}})
    return replace(scene, film=replace(scene.film, width=width, height=height))


def _points(positions, directions=None, power=(1.0, 0.8, 0.6), medium=0) -> PointBatch:
    positions = np.asarray(positions, float)
    n = len(positions)
    if directions is None:
        directions = np.random.default_rng(11).normal(size=(n, 3))
    d = np.asarray(directions, float)
    d = d / np.linalg.norm(d, axis=1, keepdims=True)
    return PointBatch.build(positions, d, np.tile(power, (n, 1)), np.full(n, medium),
                            np.zeros(n, int))


@pytest.mark.parametrize("kernel", KERNELS)
def test_box_medium(gpu_ctx, kernel):
    # spotlight_fog: the camera outside the fog box (a vacuum leg first), g = 0.3, a floor
    # and a sphere that occlude photons behind them.
    scene = load_scene(data_folder("scenes") / "spotlight_fog.toml")
    scene = replace(scene, film=replace(scene.film, width=64, height=48),
                    render=replace(scene.render, kernel=kernel))
    prepared = prepare(scene)
    points = shoot_pass(prepared, 1, 8000, store_points=True).points
    _compare(gpu_ctx, prepared, points, 0.04, min_lit=500)


@pytest.mark.parametrize(("kernel", "g"), [("box", 0.6), ("epanechnikov", -0.4)])
def test_medium_filling_the_scene_camera_inside(gpu_ctx, kernel, g):
    data = {**FOG_BOX, "medium": [{**FOG_BOX["medium"][0], "g": g}],
            "shape": [{"type": "quad", "center": [0.0, -1.0, 0.0], "normal": [0.0, 1.0, 0.0],
                       "size": [6.0, 6.0]}]}
    prepared = prepare(_scene(data, max_bounces=3, kernel=kernel))
    assert prepared.camera_medium == 0
    points = shoot_pass(prepared, 1, 3000, store_points=True).points
    _compare(gpu_ctx, prepared, points, 0.05, min_lit=1000)


def test_points_half_behind_a_wall(gpu_ctx):
    data = {**FOG_BOX,
            "shape": [{"type": "quad", "center": [0.5, 0.0, 1.0], "normal": [0.0, 0.0, 1.0],
                       "size": [1.0, 3.0]}]}
    prepared = prepare(_scene(data))
    x = np.linspace(-0.9, 0.9, 37)
    points = _points(np.column_stack([x, 0.3 * np.sin(5 * x), np.zeros_like(x)]))
    ref = _compare(gpu_ctx, prepared, points, 0.05, min_lit=40)
    # The quad hides the right half (x > 0): the reference itself must show the cut.
    cols = np.flatnonzero(ref.sum(axis=(0, 2)) > 0)
    assert cols.min() < 20 and cols.max() <= 32 + 2, cols


@pytest.mark.parametrize("kernel", KERNELS)
def test_points_straddling_the_near_plane_and_behind_the_eye(gpu_ctx, kernel):
    # The camera sits at (0, 0, 3) looking down -z inside the fog box: photons within a
    # radius of the eye plane, in front of it and behind it (z > 3), beside the eye.
    prepared = prepare(_scene(FOG_BOX, kernel=kernel))
    rng = np.random.default_rng(4)
    n = 80
    lateral = rng.uniform(0.2, 0.6, n)
    phi = rng.uniform(0, 2 * np.pi, n)
    z = 3.0 + rng.uniform(-0.15, 0.15, n)
    points = _points(np.column_stack([lateral * np.cos(phi), lateral * np.sin(phi), z]))
    eye_plane_distance = points["position"][:, 2] - 3.0
    assert (eye_plane_distance > 0).sum() > 20  # behind the eye
    _compare(gpu_ctx, prepared, points, 0.3, min_lit=500)


@pytest.mark.parametrize("kernel", KERNELS)
def test_eye_inside_a_disc(gpu_ctx, kernel):
    # D < r (full-screen quad), D just above the full-screen threshold (a quad ~7 r wide
    # that crosses the eye plane) and D = 2 r in front of the eye.
    prepared = prepare(_scene(FOG_BOX, kernel=kernel))
    r = 0.3
    eye = prepared.camera.position
    offsets = np.array([[0.05, 0.02, -0.1], [0.6 * 1.02 * r, 0.0, -0.8 * 1.02 * r],
                        [0.3, 0.2, -2 * r]])
    _compare(gpu_ctx, prepared, _points(eye + offsets), r, min_lit=1500)


def test_photons_whose_projection_leaves_the_medium(gpu_ctx):
    # spotlight_fog's fog box ends at x = 1.5. Photons just inside that face are counted
    # only on rays whose projection point lies inside the fog (docs/theory.md 2.2; the CPU's
    # CameraLeg): the GPU reads which ray intervals scatter from CameraTextures.
    scene = load_scene(data_folder("scenes") / "spotlight_fog.toml")
    prepared = prepare(replace(scene, film=replace(scene.film, width=64, height=48)))
    y, z = np.meshgrid(np.linspace(0.3, 1.8, 16), np.linspace(-1.4, -0.6, 8))
    points = _points(np.column_stack([np.full(y.size, 1.48), y.ravel(), z.ravel()]))
    r = 0.08
    # A good share of the (pixel, photon) pairs within r must project outside the box.
    cam = prepared.camera
    dirs = cam.pixel_directions(JITTER)
    w = points["position"][None] - cam.position
    t = np.einsum("rpc,rc->rp", w, dirs)
    d2 = np.sum(np.cross(w, dirs[:, None]) ** 2, axis=2)
    feet = cam.position + t[..., None] * dirs[:, None]
    near = d2 < r * r
    outside = near & (feet[..., 0] > 1.5)
    assert outside.sum() > 0.2 * near.sum(), (outside.sum(), near.sum())
    _compare(gpu_ctx, prepared, points, r, min_lit=60)


@pytest.mark.parametrize("kernel", KERNELS)
def test_kernel_value_against_the_formula(gpu_ctx, kernel):
    """One photon beside the ray of one pixel: that pixel holds K2(d) f Φ e^{-σt t} with
    K2 = 1/(πr²) (box) or 2(1 - d²/r²)/(πr²) (Epanechnikov), the formula of docs/theory.md §1."""
    prepared = prepare(_scene(FOG_BOX, kernel=kernel))
    cam = prepared.camera
    row, col, t, r = 20, 37, 2.0, 0.05
    ray = cam.pixel_directions(JITTER).reshape(cam.height, cam.width, 3)[row, col]
    side = np.cross(ray, [0.0, 1.0, 0.0])
    side /= np.linalg.norm(side)
    d = 0.4 * r
    omega = np.array([0.6, 0.0, -0.8])
    points = _points((cam.position + t * ray + d * side)[None], omega[None], (1.0, 2.0, 3.0))
    gpu = GpuBackend(prepared, gpu_ctx, estimator="bp2d")
    try:
        image = gpu.render_pass(BeamBatch.empty(), r, JITTER, points)
    finally:
        gpu.close()
    norm = 1.0 / (math.pi * r * r) if kernel == "box" else 2.0 * (1 - 0.16) / (math.pi * r * r)
    sigma_t = prepared.media.sigma_t[0]
    expected = norm * hg(float(omega @ -ray), 0.0) * np.array([1.0, 2.0, 3.0]) \
        * np.exp(-sigma_t * t)
    assert image[row, col] == pytest.approx(expected, rel=1e-4)


def test_progressive_gpu_equals_cpu(gpu_ctx):
    """Whole runs through Renderer: the same photons, radii (the r² rule) and jitter."""
    scene = _scene({**FOG_BOX, "medium": [{**FOG_BOX["medium"][0], "g": 0.3}]}, 32, 24,
                   jitter=True, beams_per_pass=3000, max_bounces=2)
    prepared = prepare(scene)
    cpu = Renderer(prepared, CpuBackend(prepared, estimator="bp2d"))
    gpu = Renderer(prepared, GpuBackend(prepared, gpu_ctx, estimator="bp2d"))
    try:
        cpu.run(4)
        gpu.run(4)
    finally:
        gpu.close()
    assert gpu.backend.blur_dimension == 2 and gpu.backend.needs_points
    assert gpu.last_radius == pytest.approx(cpu.last_radius)
    assert gpu.counters.values["Shooter/volume photons"] > 10_000
    assert rel_rmse(gpu.image, cpu.image) < TOLERANCE
    assert gpu.backend.point_pass.reallocations == 1  # the instance buffer is reused


def _blocks(img: np.ndarray, block: int) -> np.ndarray:
    h, w = img.shape[:2]
    return img.reshape(h // block, block, w // block, block, 3).mean(axis=(1, 3))


def test_gpu_bp2d_converges_to_quadrature(gpu_ctx):
    """The analytic single-scattering scene at g = 0, 16×16, 48 passes of 100k light paths:
    8×8 blocks within 5 % and the image mean within 3 % of the quadrature, the tolerances
    of the CPU bp2d in tests/unit/test_estimators.py."""
    scene = single_scattering_scene(0.0)
    scene = replace(scene, film=replace(scene.film, width=16, height=16),
                    render=replace(scene.render, beams_per_pass=100_000))
    prepared = prepare(scene)
    renderer = Renderer(prepared, GpuBackend(prepared, gpu_ctx, estimator="bp2d"))
    try:
        renderer.run(48)
    finally:
        renderer.close()
    img = renderer.image
    ref = single_scattering_reference(prepared, 0.0)
    blocks = _blocks(img, 8) / _blocks(ref, 8) - 1.0
    overall = img.mean(axis=(0, 1)) / ref.mean(axis=(0, 1)) - 1.0
    assert np.abs(blocks).max() < 0.05, blocks
    assert np.abs(overall).max() < 0.03, overall


def test_unsupported_estimators_and_grid_media_are_refused():
    prepared = prepare(_scene(FOG_BOX))
    with pytest.raises(ValueError, match="no GPU implementation"):
        GpuBackend(prepared, estimator="pp3d")
    with pytest.raises(ValueError, match="unknown estimator"):
        GpuBackend(prepared, estimator="bb4d")
    grid = prepare(load_scene(data_folder("scenes") / "smoke_shaft.toml"))
    with pytest.raises(ValueError, match="homogeneous media only"):
        GpuBackend(grid, estimator="bp2d")


def test_cli_renders_and_compares_points_on_the_gpu(gl_ctx, tmp_path):
    """`beamviz render --estimator bp2d` and `beamviz compare --backend gpu` end to end (in a
    subprocess, which makes its own context)."""
    scene = data_folder("scenes") / "spotlight_fog.toml"
    small = ["--width", "16", "--height", "12", "--passes", "2"]

    def cli(*args):
        proc = subprocess.run([sys.executable, "-m", "beamviz.cli", *map(str, args)],
                              capture_output=True, text=True, timeout=300, check=False)
        assert proc.returncode == 0, proc.stderr
        return proc

    output = tmp_path / "points.exr"
    cli("render", scene, "-o", output, *small, "--beams-per-pass", "500", "--estimator",
        "bp2d", "--quiet")
    image, meta = read_exr(output)
    assert meta["estimator"] == "bp2d" and meta["backend"] == "gpu"
    assert image.shape == (12, 16, 3) and image.max() > 0
    cli("compare", scene, "--estimators", "bb1d,bp2d", "--backend", "gpu", "--no-jitter",
        *small, "--out", tmp_path / "cmp")
    with open(tmp_path / "cmp" / "compare.csv", newline="") as f:
        rows = {r["estimator"]: r for r in csv.DictReader(f)}
    assert {r["backend"] for r in rows.values()} == {"gpu"}
    assert int(rows["bp2d"]["dimension"]) == 2 and int(rows["bp2d"]["points"]) > 0
    assert int(rows["bp2d"]["beams"]) == 0 and int(rows["bb1d"]["beams"]) > 0
    assert all(0 < float(r["rel_rmse"]) < math.inf for r in rows.values())
    assert all(float(r["estimate_seconds"]) > 0 for r in rows.values())
    assert read_exr(tmp_path / "cmp" / "reference.exr")[1]["backend"] == "gpu"
