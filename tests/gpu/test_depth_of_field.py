"""Thin-lens depth of field: one lens sample per pass, on both backends.

A small lit square on the focus plane stays sharp; one at half the focus distance spreads by
the thin-lens circle of confusion. For lens radius R, focus distance f and depth d, the
blur disk on the focus plane has diameter 2R|d - f|/d; its radius ρ in pixels adds ρ²/4 to
the image's variance along each axis (uniform disk), on top of the square's own spread.
With N passes the estimated disk variance has a relative standard error of √(1/N) per axis
(the uniform disk's per-axis kurtosis is 2), √(1/2N) for the mean of both axes: 3.5 % at
N = 400, so 12 % is a 3.4σ bound.
"""

from __future__ import annotations

import numpy as np
import pytest

from beamviz.beams import BeamBatch
from beamviz.render import Renderer, pass_camera
from beamviz.render_cpu import CpuBackend
from beamviz.render_gpu import GpuBackend
from beamviz.scene.load import scene_from_dict
from beamviz.scene.prepare import prepare

LENS, FOCUS, SIZE, FOV = 0.1, 3.0, 64, 30.0


def _scene(lens_radius: float, passes: int = 400):
    return scene_from_dict({
        "film": {"width": SIZE, "height": SIZE},
        "camera": {"position": [0.0, 0.0, 3.0], "look_at": [0.0, 0.0, 0.0], "fov": FOV,
                   "lens_radius": lens_radius, "focus_distance": FOCUS},
        "render": {"passes": passes, "beams_per_pass": 1, "seed": 5, "jitter": True},
        "light": [{"type": "point", "position": [0.0, 0.0, 2.9], "power": [50.0] * 3}],
        "shape": [  # a square on the focus plane (left) and one at half that depth (right)
            {"type": "quad", "center": [-0.3, 0.0, 0.0], "normal": [0.0, 0.0, 1.0],
             "size": [0.06, 0.06]},
            {"type": "quad", "center": [0.15, 0.0, 1.5], "normal": [0.0, 0.0, 1.0],
             "size": [0.03, 0.03]},
        ],
    })


def _spread(img: np.ndarray, columns: slice) -> tuple[np.ndarray, np.ndarray]:
    """Centroid and per-axis variance (pixels) of the image's luminance in `columns`."""
    lum = img[:, columns].sum(axis=2)
    ys, xs = np.mgrid[0:lum.shape[0], 0:lum.shape[1]]
    w = lum / lum.sum()
    mean = np.array([(w * xs).sum(), (w * ys).sum()])
    var = np.array([(w * (xs - mean[0]) ** 2).sum(), (w * (ys - mean[1]) ** 2).sum()])
    return mean, var


def _render(ctx, lens_radius):
    prepared = prepare(_scene(lens_radius))
    renderer = Renderer(prepared, GpuBackend(prepared, ctx))
    try:
        renderer.run(prepared.settings.passes)
    finally:
        renderer.close()
    return renderer.image


@pytest.mark.parametrize("pass_index", [1, 3])  # lens offsets mostly along x, and along y
def test_lens_pass_gpu_equals_cpu(gpu_ctx, pass_index):
    prepared = prepare(_scene(LENS))
    camera = pass_camera(prepared, pass_index)
    assert np.linalg.norm(camera.lens_offset) > 0.01
    cpu = CpuBackend(prepared).render_pass(BeamBatch.empty(), 0.01, (0.2, -0.1), None,
                                           pass_index, camera)
    gpu_backend = GpuBackend(prepared, gpu_ctx)
    try:
        gpu = gpu_backend.render_pass(BeamBatch.empty(), 0.01, (0.2, -0.1), None, pass_index,
                                      camera)
    finally:
        gpu_backend.close()
    # The background is black (no medium), so a pixel is lit exactly where its ray sees a
    # square: 13 and 8 pixels for these two lens samples.
    cpu_lit, gpu_lit = cpu.sum(axis=2) > 0, gpu.sum(axis=2) > 0
    assert cpu_lit.sum() >= 6, f"the case lights only {cpu_lit.sum()} pixels: it tests nothing"
    assert np.all(np.isfinite(gpu)) and np.all(gpu >= 0)
    # Both backends take the same thin-lens ray through the same jittered pixel centre (the
    # GPU by a sheared frustum, the CPU by a ray from the lens point), so where both see a
    # square they shade the same point: float32 shading, within 1e-5 (measured 3e-7).
    both = cpu_lit & gpu_lit
    np.testing.assert_allclose(gpu[both], cpu[both], rtol=1e-5)
    # A pixel can be lit on one side only if its centre lies within float32 rounding
    # (~1e-5 pixel) of a square's edge, a chance of ~1e-5 per edge pixel: at most one such
    # pixel, and no brighter than the squares' own shading.
    flipped = cpu_lit ^ gpu_lit
    assert flipped.sum() <= 1, np.argwhere(flipped)
    assert gpu.max() <= cpu.max() * (1 + 1e-5)


def test_focus_plane_stays_sharp_and_defocus_matches_the_circle_of_confusion(gpu_ctx):
    pinhole, lens = _render(gpu_ctx, 0.0), _render(gpu_ctx, LENS)
    left, right = slice(0, SIZE // 2), slice(SIZE // 2, SIZE)
    mean_p, var_p = _spread(pinhole, left)
    mean_l, var_l = _spread(lens, left)
    assert np.all(np.abs(mean_l - mean_p) < 0.1) and np.all(np.abs(var_l - var_p) < 0.05)

    pixel_at_focus = 2 * FOCUS * np.tan(np.radians(FOV) / 2) / SIZE  # m per pixel there
    depth = 1.5
    rho = LENS * abs(depth - FOCUS) / depth / pixel_at_focus  # blur radius in pixels
    mean_p, var_p = _spread(pinhole, right)
    mean_l, var_l = _spread(lens, right)
    added = float(np.mean(var_l - var_p))
    assert abs(added / (rho**2 / 4) - 1.0) < 0.12, (added, rho**2 / 4)
    assert np.all(np.abs(mean_l - mean_p) < 0.25)
