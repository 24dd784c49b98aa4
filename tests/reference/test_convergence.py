"""The error of progressive Beam×Beam 1D against the analytic single-scattering reference
(tests/analytic.py: a point light in a fog box, every camera ray ≥ 0.35 m from the light, so
the radiance is smooth in view) falls at the rate docs/theory.md §3 predicts.

Theory (docs/theory.md §3.2, §9), blur dimension D = 1, passes numbered from 1, r_i ∝ i^{α−1}:

- noise: pass i has variance ∝ 1/r_i ∝ i^{1−α}, so the running mean of N passes has variance
  ∝ N^{−α} and an RMSE ∝ N^{−α/2}: −0.4 at α = 0.8;
- bias: a symmetric kernel on smooth radiance biases pass i by ∝ r_i² ∝ i^{−2(1−α)}, and the
  running mean (a Cesàro mean) by ∝ N^{−2(1−α)}: also −0.4 at α = 0.8 (the balance that makes
  α* = 4/(D + 4) = 0.8 optimal). Where the radiance has edges the bias is first order, ∝ r,
  i.e. N^{−(1−α)} = N^{−0.2}; there are none in view here.

So the RMSE's log-log slope against passes is −0.4 once both terms are asymptotic. The band
[−0.5, −0.3] allows for what comes before that: the part of each pass's variance that does
not grow as r shrinks falls like N^{−1} (steeper, towards −0.5), and the Cesàro mean of the
bias carries a −ζ(0.4)-type 1/N correction that flattens the early bias slope to about −0.32
over passes 8…64. Measured: −0.38 over passes 16…256, fitted with every octave weighted alike
on the mean MSE of three seeds (one seed's curve wanders by about ±0.1 in slope, which is why
three are averaged).

With α = 1 the radius never shrinks: the noise still falls like N^{−1/2}, but the bias of the
fixed radius stays, so the RMSE flattens onto it (measured slope +0.005 over passes 24…96,
error 5.4 % at r = 0.3 m), and two independent runs agree with each other far better than with the
truth.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from beamviz.accuracy import metrics
from beamviz.render import Renderer
from beamviz.scene.prepare import prepare
from tests.analytic import single_scattering_reference, single_scattering_scene

PATHS = 5000


def _run(make_backend, *, alpha: float, radius: float, passes: int, seed: int, ref=None):
    scene = single_scattering_scene(0.0)
    scene = replace(scene, render=replace(scene.render, alpha=alpha, radius=radius,
                                          beams_per_pass=PATHS, seed=seed))
    prepared = prepare(scene)
    if ref is None:
        ref = single_scattering_reference(prepared, 0.0)
    renderer = Renderer(prepared, make_backend(prepared))
    mse: list[float] = []
    try:
        renderer.run(passes, on_pass=lambda i: mse.append(metrics.rel_mse(renderer.image, ref)))
        image = renderer.image.copy()
    finally:
        renderer.close()
    return np.array(mse), image, ref


def test_rmse_slope_at_alpha_0_8(make_backend):
    passes, ref, curves = 256, None, []
    for seed in (1, 2, 3):
        mse, _, ref = _run(make_backend, alpha=0.8, radius=0.05, passes=passes, seed=seed,
                           ref=ref)
        curves.append(mse)
    n = np.arange(1, passes + 1)
    rmse = np.sqrt(np.mean(curves, axis=0))  # E[MSE] over seeds, then the root
    slope = metrics.octave_slope(n, rmse, 16, passes)  # each octave 16…256 weighs the same
    print(f"slope {slope:.3f}, final rel RMSE {rmse[-1]:.4f}")
    assert -0.5 < slope < -0.3, slope
    assert rmse[-1] < 0.02


def test_alpha_1_plateaus_at_the_bias(make_backend):
    passes, radius = 96, 0.3
    a_mse, a_img, ref = _run(make_backend, alpha=1.0, radius=radius, passes=passes, seed=1)
    b_mse, b_img, _ = _run(make_backend, alpha=1.0, radius=radius, passes=passes, seed=2,
                           ref=ref)
    n = np.arange(1, passes + 1)
    rmse = np.sqrt(0.5 * (a_mse + b_mse))
    slope = metrics.octave_slope(n, rmse, 24, passes)
    print(f"alpha 1: slope {slope:.3f}, rel RMSE {rmse[23]:.4f} -> {rmse[-1]:.4f}")
    assert abs(slope) < 0.05, slope
    assert rmse[-1] > 0.93 * rmse[23]
    # The plateau is bias, not noise: the two runs are much closer to each other than to the
    # truth (their difference holds only noise).
    between = metrics.rel_rmse(a_img, b_img) / np.sqrt(2.0)
    assert between < 0.3 * rmse[-1], (between, rmse[-1])
    # Shrinking the same initial radius (α = 0.8) gets well below the plateau.
    shrink, _, _ = _run(make_backend, alpha=0.8, radius=radius, passes=passes, seed=1, ref=ref)
    assert np.sqrt(shrink[-1]) < 0.5 * rmse[-1], (np.sqrt(shrink[-1]), rmse[-1])
