"""Near-parallel camera-ray/beam pairs (beamviz.estimators.bb1d, docs/numerics.md).

Pairs with sin²θ < PARALLEL_EPS were once dropped, which left a black disc around the axis of
a sunbeam seen end-on. They now use the Beam×Beam 2D form; these tests check it against an
independent quadrature of single scattering, and check its pieces (the chord, the float32
closest points the GPU computes) against brute force and float64.
"""

from __future__ import annotations

import numpy as np
import pytest

from beamviz.estimators.bb1d import _chord
from beamviz.numerics import PARALLEL_EPS
from beamviz.render import Renderer
from beamviz.render_cpu import CpuBackend
from beamviz.scene.prepare import prepare
from tests.sunbeam import BEAMS, PASSES, TOLERANCE, block_errors, sunbeam_reference, sunbeam_scene


@pytest.mark.slow
@pytest.mark.parametrize(("g", "looking_up"), [(0.0, True), (0.9, True), (-0.9, False)])
def test_cpu_sunbeam_seen_end_on_matches_the_quadrature(g, looking_up):
    # 8×8 pixels (±0.25°): the near-parallel disc and a ring of ordinary pairs around it.
    prepared = prepare(sunbeam_scene(g, looking_up=looking_up, beams=BEAMS, size=8))
    renderer = Renderer(prepared, CpuBackend(prepared))
    renderer.run(PASSES)
    errors = block_errors(renderer.image, sunbeam_reference(prepared))
    assert np.abs(errors).max() < TOLERANCE, errors


def _brute_chord(a, b, c, z):
    inside = a * z * z + 2 * b * z + c < 0
    return (z[inside].min(), z[inside].max()) if inside.any() else None


@pytest.mark.parametrize(("a", "b", "c"), [
    (1e-6, 0.3, -0.02),      # near parallel, two finite roots
    (1e-12, -1e-4, 0.001),   # almost a line
    (0.0, 0.5, -0.1),        # exactly parallel, tilted distance: a half-line
    (0.0, 0.0, -0.1),        # exactly parallel inside the disc: everywhere
    (0.0, 0.0, 0.1),         # exactly parallel outside: nowhere
    (1e-6, 0.0, 0.01),       # never within the radius
    (2e-6, 1e-5, -1e-3),
])
def test_chord_matches_brute_force(a, b, c):
    z0, z1 = (float(x[0]) for x in _chord(np.array([a]), np.array([b]), np.array([c])))
    z = np.linspace(-1e5, 1e5, 2_000_001)
    expected = _brute_chord(a, b, c, z)
    if expected is None:
        assert not z1 > z0
        return
    lo, hi = expected
    step = z[1] - z[0]
    assert z0 <= lo + step and (z0 >= lo - step or lo == z[0])
    assert z1 >= hi - step and (z1 <= hi + step or hi == z[-1])


def _closest_points_float32(w0, direction, m, b, wc, *, from_m: bool):
    """t_b and v_b as the GPU computes them in float32, from the float64-made m = ω_b × w0
    and b = w0·ω_b: either −(m·n)/|n|² (n = ω_c × ω_b, then v_b = t_b cos − b) or the
    textbook (a − b cos)/sin²θ and (a cos − b)/sin²θ."""
    f = np.float32
    wc, d, m, w0, b = (np.asarray(x, f) for x in (wc, direction, m, w0, b))
    n = np.cross(wc, d).astype(f)
    sin2 = np.einsum("ij,ij->i", n, n).astype(f)
    cos = np.einsum("ij,ij->i", wc, d).astype(f)
    if from_m:
        t = (-np.einsum("ij,ij->i", m, n) / sin2).astype(f)
        return t, (t * cos - b).astype(f)
    a = np.einsum("ij,ij->i", wc, w0).astype(f)
    return ((a - b * cos) / sin2).astype(f), ((a * cos - b) / sin2).astype(f)


def test_closest_points_from_m_are_accurate_near_parallel_in_float32():
    """At sin²θ ≈ 1e-5 the GPU's t_b = −(m·n)/|n|² (with m formed in float64) keeps its
    float32 error near 1e-5, where (a − b cos)/sin²θ loses two thirds of its digits."""
    rng = np.random.default_rng(3)
    count = 20_000
    wc = rng.normal(size=(count, 3))
    wc /= np.linalg.norm(wc, axis=1, keepdims=True)
    tilt = rng.normal(size=(count, 3))
    tilt -= np.einsum("ij,ij->i", tilt, wc)[:, None] * wc
    tilt /= np.linalg.norm(tilt, axis=1, keepdims=True)
    sin = np.sqrt(PARALLEL_EPS * rng.uniform(1.0, 2.0, count))
    sign = rng.choice([-1.0, 1.0], count)
    direction = sign[:, None] * (np.sqrt(1 - sin**2)[:, None] * wc + sin[:, None] * tilt)
    # A beam whose closest point lies 2–10 m along the camera ray, 0–3 cm from it.
    t_true = rng.uniform(2.0, 10.0, count)
    offset = np.cross(wc, direction)
    offset /= np.linalg.norm(offset, axis=1, keepdims=True)
    v_true = rng.uniform(0.5, 5.0, count)
    w0 = (t_true[:, None] * wc + rng.uniform(0, 0.03, count)[:, None] * offset
          - v_true[:, None] * direction)
    m = np.cross(direction, w0)
    b = np.einsum("ij,ij->i", w0, direction)
    errors = {}
    for from_m in (True, False):
        t, v = _closest_points_float32(w0, direction, m, b, wc, from_m=from_m)
        errors[from_m] = (np.percentile(np.abs(t / t_true - 1), 99),
                          np.percentile(np.abs(v / v_true - 1), 99))
    assert max(errors[True]) < 1e-3, errors
    assert errors[False][0] > 100 * errors[True][0], errors
