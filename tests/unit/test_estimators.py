"""The nine CPU estimators (docs/theory.md §2): closed forms against quadrature, the limits that
tie them together, kernel normalisation, the acceleration structure, the registry's radius
rule dimensions, and convergence on the analytic single-scattering scene.

Synthetic cases build a `Walk` by hand (rays from one eye through a vacuum gap and two
homogeneous media), so every reference below is an independent scipy quadrature of the
defining integral of docs/theory.md §2, with nothing shared with the estimator code but the
phase function.
"""

from __future__ import annotations

import functools
import itertools
import math
from dataclasses import replace

import numpy as np
import pytest
from scipy import integrate

from beamviz.beams import BeamBatch, PointBatch
from beamviz.camera_trace import trace_camera
from beamviz.estimators import bb1d, beams2d, beams3d, points, registry
from beamviz.estimators.common import (
    CameraLeg,
    exp_poly_integral,
    kernel_2d,
    kernel_3d,
    march_samples,
)
from beamviz.estimators.spatial import RayBins
from beamviz.progressive import radius_at
from beamviz.resources import data_folder
from beamviz.scene.load import load_scene
from beamviz.scene.prepare import prepare
from beamviz.shoot.rng import STREAM_ESTIMATOR, pass_rng
from beamviz.shoot.shooter import shoot_pass
from beamviz.tracing import Walk
from tests.analytic import single_scattering_reference, single_scattering_scene
from tests.scenes import fog_box

# --- synthetic set-up ------------------------------------------------------------------

MEDIUM_A = {"name": "a", "type": "homogeneous", "sigma_a": [0.1, 0.1, 0.1],
            "sigma_s": [0.4, 0.3, 0.2], "g": 0.3,
            "box": {"min": [-4.0, -4.0, -4.0], "max": [4.0, 4.0, 0.0]}}
MEDIUM_B = {"name": "b", "type": "homogeneous", "sigma_a": [0.3, 0.3, 0.3],
            "sigma_s": [0.2, 0.5, 0.1], "g": -0.2,
            "box": {"min": [-4.0, -4.0, 1.0], "max": [4.0, 4.0, 4.0]}}


@pytest.fixture(scope="module")
def media():
    """Two media: a (σt 0.5/0.4/0.3, g 0.3) and b (σt 0.5/0.8/0.4, g -0.2)."""
    return prepare(fog_box(**{"medium": [MEDIUM_A, MEDIUM_B]})).media


# Camera-ray intervals of the synthetic walks: (end t, medium id); -1 is vacuum.
SEGMENTS = [(0.7, -1), (2.2, 0), (3.1, 1), (4.0, 0)]


def make_walk(n: int, segments=SEGMENTS) -> Walk:
    k = len(segments)
    bounds = np.zeros((n, k + 1))
    bounds[:, 1:] = [s[0] for s in segments]
    medium = np.tile([s[1] for s in segments], (n, 1))
    end = np.full(n, segments[-1][0])
    return Walk(bounds, medium, end, np.full(n, -1))


def tau_camera(t: float, sigma_t: np.ndarray, segments=SEGMENTS) -> np.ndarray:
    """Reference optical depth along a synthetic camera ray."""
    tau, start = np.zeros(3), 0.0
    for end, med in segments:
        if med >= 0:
            tau = tau + sigma_t[med] * max(0.0, min(t, end) - start)
        start = end
    return tau


def medium_at(t: float, segments=SEGMENTS) -> int:
    start = 0.0
    for end, med in segments:
        if start <= t < end:
            return med
        start = end
    return -1


def unit(v) -> np.ndarray:
    v = np.asarray(v, float)
    return v / np.linalg.norm(v)


def one_beam(origin, direction, length, medium=0, power=(1.0, 2.0, 3.0)) -> BeamBatch:
    return BeamBatch.build(np.array([origin], float), np.array([unit(direction)]),
                           np.array([length], float), np.array([power], float),
                           np.array([medium]), np.array([0]), np.array([0]))


def phase(omega, omega_c, g) -> float:
    """f(ω, -ω_c) by the textbook HG formula (tests/analytic.hg's convention)."""
    cos = float(np.dot(omega, -omega_c))
    return (1 - g * g) / (4 * math.pi * (1 + g * g - 2 * g * cos) ** 1.5)


def quad(f, a, b, points=None) -> float:
    return integrate.quad(f, a, b, points=points, limit=400, epsabs=0.0, epsrel=1e-11)[0]


def piecewise_quad(f, state, lo: float, hi: float, samples: int = 4001) -> float:
    """∫_lo^hi f, split where `state(x)` (support flag, medium, ...) changes: the changes are
    found on a fine scan and refined by bisection, so quad only sees smooth pieces."""
    xs = np.linspace(lo, hi, samples)
    states = [state(x) for x in xs]
    cuts = [lo]
    for i in range(samples - 1):
        if states[i] != states[i + 1]:
            a, b = xs[i], xs[i + 1]
            for _ in range(60):
                m = 0.5 * (a + b)
                a, b = (m, b) if state(m) == states[i] else (a, m)
            cuts.append(0.5 * (a + b))
    cuts.append(hi)
    return sum(quad(f, a, b) for a, b in itertools.pairwise(cuts) if b > a)


# --- kernels and the exponential integral ---------------------------------------------


@pytest.mark.parametrize("kernel", ["box", "epanechnikov"])
@pytest.mark.parametrize("r", [1e-3, 0.05, 2.0])
def test_kernels_2d_and_3d_integrate_to_one(kernel, r):
    disc = quad(lambda d: 2 * math.pi * d * float(kernel_2d(np.array(d * d), r, kernel)),
                0, 1.5 * r, points=[r])
    ball = quad(lambda d: 4 * math.pi * d * d * float(kernel_3d(np.array(d * d), r, kernel)),
                0, 1.5 * r, points=[r])
    assert disc == pytest.approx(1.0, rel=1e-9)
    assert ball == pytest.approx(1.0, rel=1e-9)


@pytest.mark.parametrize("kappa", [-3.0, -1e-7, 0.0, 1e-9, 0.3, 2.0, 60.0])
@pytest.mark.parametrize("coef", [(1.0, 0.0, 0.0), (0.2, 1.3, -0.9)])
def test_exp_poly_integral_matches_quadrature(kappa, coef):
    tau_a, length = 0.7, 0.8
    c0, c1, c2 = coef

    def f(s):
        return (c0 + c1 * s + c2 * s * s) * math.exp(-(tau_a + kappa * s))

    expected = quad(f, 0.0, length)
    k = np.full((1, 3), kappa)
    c = [np.array([x]) for x in coef]
    got = exp_poly_integral(np.full((1, 3), tau_a), k, np.array([length]), *c)
    assert got[0] == pytest.approx(np.full(3, expected), rel=1e-12, abs=1e-300)


def test_march_samples_are_the_stratified_grid():
    pair, t = march_samples(np.array([0.0, 1.05, 2.0]), np.array([0.35, 1.3, 1.0]),
                            np.array([0.5, 0.25, 0.9]), 0.1)
    assert np.array_equal(pair, [0, 0, 0, 1, 1])  # the third range is empty
    assert t == pytest.approx([0.05, 0.15, 0.25, 1.125, 1.225])


# --- closed forms against quadrature ----------------------------------------------------

EYE = np.array([0.2, -0.1, 0.3])
RAY = unit([0.3, -0.2, 1.0])


def camera(rays=(RAY,)):
    d = np.array(rays, float)
    return EYE, d, make_walk(len(d))


@pytest.mark.parametrize("kernel", ["box", "epanechnikov"])
@pytest.mark.parametrize("t_point", [1.5, 0.72, 2.25, 3.95])  # inside, at gaps and ends
def test_bp3d_and_bp2d_against_quadrature(media, kernel, t_point):
    eye, dirs, walk = camera()
    r = 0.09
    side = unit(np.cross(RAY, [0.0, 1.0, 0.0]))
    d_perp = 0.04
    x = eye + t_point * RAY + d_perp * side
    omega = unit([0.5, 0.4, -0.2])
    med = max(medium_at(t_point), 0)
    pts = PointBatch.build(x[None], omega[None], np.array([[1.0, 2.0, 3.0]]), np.array([med]),
                           np.array([0]))
    leg = CameraLeg.from_walk(walk, media)
    f = phase(omega, RAY, media.g[med])
    h = math.sqrt(r * r - d_perp * d_perp)
    norm = 3 / (4 * math.pi * r**3) * (1.0 if kernel == "box" else 2.5)
    expected = np.zeros(3)
    for ch in range(3):
        def integrand(t, ch=ch):
            if medium_at(t) < 0:
                return 0.0
            prof = 1.0 if kernel == "box" else 1 - (d_perp**2 + (t - t_point) ** 2) / r**2
            return norm * prof * math.exp(-tau_camera(t, media.sigma_t)[ch])
        expected[ch] = quad(integrand, max(t_point - h, 0), min(t_point + h, 4.0),
                            points=[0.7, 2.2, 3.1]) * f * (ch + 1)
    got = points.bp3d(eye, dirs, leg, pts, media, r, kernel)[0]
    assert got == pytest.approx(expected, rel=1e-9)
    # BRE: the disc at the projection, nothing when the projection is in vacuum.
    k2 = (1 if kernel == "box" else 2 * (1 - d_perp**2 / r**2)) / (math.pi * r * r)
    bre = k2 * np.exp(-tau_camera(t_point, media.sigma_t)) * f * np.array([1.0, 2.0, 3.0])
    if medium_at(t_point) < 0:
        bre = np.zeros(3)
    assert points.bp2d(eye, dirs, leg, pts, media, r, kernel)[0] == pytest.approx(bre,
                                                                                 rel=1e-12)


def _crossing(t_cross, v_cross, u, omega_b, length):
    """A beam whose closest approach to RAY is at (t_cross, v_cross), at distance u."""
    n = unit(np.cross(RAY, omega_b))
    origin = EYE + t_cross * RAY + u * n - v_cross * omega_b
    return one_beam(origin, omega_b, length)


BEAM_CASES = {
    # name: (t_cross, v_cross, u, beam direction, length)
    "oblique, crossing a medium boundary": (2.15, 0.8, 0.03, unit([1.0, 0.3, 0.4]), 2.0),
    "near the beam's end": (1.4, 0.02, 0.05, unit([-0.4, 1.0, 0.2]), 1.0),
    "towards the eye (kappa ~ 0)": (1.6, 1.0, 0.01, -unit(RAY + np.array([0.0, 0.0, 0.02])), 2.0),
    "straight on": (1.3, 0.5, 0.06, unit(np.cross(RAY, [0.0, 1.0, 0.0])), 1.5),
}


def _beam_reference_1d(media, beams, r, kernel, variable):
    """Reference bb2d (variable 'v': §2.7, 't': §2.8) by quadrature, σs and g of the beam's
    medium (0), Tr_c through the synthetic walk."""
    o, w, ell = beams["origin"][0], beams["direction"][0], beams["length"][0]
    sig_b, sig_s, g = media.sigma_t[0], media.sigma_s[0], media.g[0]
    f = phase(w, RAY, g)
    norm = (1 if kernel == "box" else 2) / (math.pi * r * r)

    def geometry(x):
        if variable == "v":
            p = o + x * w
            return float(np.dot(p - EYE, RAY)), x, float(np.sum(np.cross(p - EYE, RAY) ** 2))
        p = EYE + x * RAY
        return x, float(np.dot(p - o, w)), float(np.sum(np.cross(p - o, w) ** 2))

    def state(x):
        t, v, d2 = geometry(x)
        return (d2 < r * r and 0 <= v <= ell and 0 <= t <= 4.0, medium_at(t))

    out = np.zeros(3)
    for ch in range(3):
        def integrand(x, ch=ch):
            t, v, d2 = geometry(x)
            if not state(x)[0]:
                return 0.0
            prof = 1.0 if kernel == "box" else 1 - d2 / r**2
            return norm * prof * math.exp(-tau_camera(t, media.sigma_t)[ch] - sig_b[ch] * v)
        lo, hi = (0.0, ell) if variable == "v" else (0.0, 4.0)
        out[ch] = piecewise_quad(integrand, state, lo, hi)
    return out * sig_s * f * beams["power"][0]


@pytest.mark.parametrize("kernel", ["box", "epanechnikov"])
@pytest.mark.parametrize("case", list(BEAM_CASES))
def test_bb2d_closed_forms_against_quadrature(media, kernel, case):
    eye, dirs, walk = camera()
    leg = CameraLeg.from_walk(walk, media)
    beams = _crossing(*BEAM_CASES[case])
    r = 0.08
    for fn, variable in ((beams2d.bb2d_query, "v"), (beams2d.bb2d_beam, "t")):
        expected = _beam_reference_1d(media, beams, r, kernel, variable)
        assert fn(eye, dirs, leg, beams, media, r, kernel)[0] == pytest.approx(expected,
                                                                              rel=2e-7)


@pytest.mark.parametrize("kernel", ["box", "epanechnikov"])
@pytest.mark.parametrize("case", ["oblique, crossing a medium boundary", "near the beam's end"])
def test_bb3d_against_double_quadrature(media, kernel, case):
    eye, dirs, walk = camera()
    leg = CameraLeg.from_walk(walk, media)
    beams = _crossing(*BEAM_CASES[case])
    r = 0.08
    o, w, ell = beams["origin"][0], beams["direction"][0], beams["length"][0]
    f = phase(w, RAY, media.g[0])
    norm = 3 / (4 * math.pi * r**3) * (1.0 if kernel == "box" else 2.5)

    def chord(t):
        """The beam's chord [v0, v1] in the ball B(x_t, r), clipped to [0, ℓ]."""
        w_t = EYE + t * RAY - o
        v_x = float(np.dot(w_t, w))
        d2 = float(np.sum(np.cross(w_t, w) ** 2))
        if d2 >= r * r:
            return None
        h = math.sqrt(r * r - d2)
        v0, v1 = max(v_x - h, 0.0), min(v_x + h, ell)
        return (v0, v1, v_x, d2) if v1 > v0 else None

    def state(t):
        c = chord(t)
        return (c is not None, medium_at(t), c is not None and c[0] == 0.0,
                c is not None and c[1] == ell)

    expected = np.zeros(3)
    for ch in range(3):
        def outer(t, ch=ch):
            c = chord(t)
            if c is None:
                return 0.0
            v0, v1, v_x, d2 = c

            def inner(v):
                prof = 1.0 if kernel == "box" else 1 - (d2 + (v - v_x) ** 2) / r**2
                return prof * math.exp(-media.sigma_t[0, ch] * v)
            return norm * quad(inner, v0, v1) * math.exp(-tau_camera(t, media.sigma_t)[ch])
        expected[ch] = piecewise_quad(outer, state, 0.0, 4.0)
    expected *= media.sigma_s[0] * f * beams["power"][0]
    got = beams3d.bb3d(eye, dirs, leg, beams, media, r, kernel)[0]
    # 8 Gauss–Legendre nodes in φ; the clipped beam end puts a kink inside the range.
    assert got == pytest.approx(expected, rel=5e-3)
    fine = beams3d.bb3d(eye, dirs, leg, beams, media, r, kernel, nodes=64)[0]
    assert fine == pytest.approx(expected, rel=2e-4)


# --- limits between estimators ----------------------------------------------------------


def _random_rays(rng, n):
    return np.array([unit(RAY + rng.normal(scale=0.05, size=3)) for _ in range(n)])


@pytest.mark.parametrize("kernel", ["box", "epanechnikov"])
def test_pp3d_averaged_over_offsets_is_bp3d(media, kernel):
    """docs/theory.md §2.3: Beam×Point 3D is the expected value of Point×Point 3D over the
    ray-marching offsets."""
    rng = np.random.default_rng(3)
    dirs = _random_rays(rng, 24)
    walk = make_walk(len(dirs))
    leg = CameraLeg.from_walk(walk, media)
    n = 300
    t = rng.uniform(0.5, 4.1, n)
    ray = rng.integers(0, len(dirs), n)
    pos = EYE + t[:, None] * dirs[ray] + rng.normal(scale=0.05, size=(n, 3))
    pts = PointBatch.build(pos, np.array([unit(v) for v in rng.normal(size=(n, 3))]),
                           rng.uniform(0.5, 1.5, (n, 3)), rng.integers(0, 2, n), np.zeros(n))
    r = 0.1
    exact = points.bp3d(EYE, dirs, leg, pts, media, r, kernel)
    runs = 300
    marched = sum(points.pp3d(EYE, dirs, leg, pts, media, r, kernel, rng.random(len(dirs)))
                  for _ in range(runs)) / runs
    assert marched.sum(axis=0) == pytest.approx(exact.sum(axis=0), rel=0.01)
    one = points.pp3d(EYE, dirs, leg, pts, media, r, kernel, rng.random(len(dirs)))
    assert not np.allclose(one, exact, rtol=1e-3)  # one offset alone is not the chord


def _random_beams(rng, dirs, n, medium=0):
    t = rng.uniform(0.8, 2.1, n)
    ray = rng.integers(0, len(dirs), n)
    omega = np.array([unit(v) for v in rng.normal(size=(n, 3))])
    v = rng.uniform(0.0, 0.6, n)
    origin = EYE + t[:, None] * dirs[ray] + rng.normal(scale=0.04, size=(n, 3)) \
        - v[:, None] * omega
    return BeamBatch.build(origin, omega, rng.uniform(0.2, 1.2, n), rng.uniform(0.5, 1.5, (n, 3)),
                           np.full(n, medium), np.zeros(n), np.arange(n))


@pytest.mark.parametrize("kernel", ["box", "epanechnikov"])
def test_point_beam_averaged_over_offsets_is_beam_beam(media, kernel):
    """Averaged over the marching offsets, Point×Beam 3D is Beam×Beam 3D and Point×Beam 2D
    is Beam×Beam 2D with the disc ⟂ the beam (the same integrals, marched)."""
    rng = np.random.default_rng(5)
    dirs = _random_rays(rng, 16)
    leg = CameraLeg.from_walk(make_walk(len(dirs), [(4.5, 0)]), media)
    beams = _random_beams(rng, dirs, 60)
    r = 0.08
    runs = 200
    for marched_fn, exact_fn in ((beams3d.pb3d, beams3d.bb3d),
                                 (beams2d.pb2d, beams2d.bb2d_beam)):
        exact = exact_fn(EYE, dirs, leg, beams, media, r, kernel).sum(axis=0)
        marched = sum(marched_fn(EYE, dirs, leg, beams, media, r, kernel,
                                 rng.random(len(dirs))) for _ in range(runs)).sum(axis=0)
        assert marched / runs == pytest.approx(exact, rel=0.01), marched_fn.__name__


def _crossings(rng, n, perpendicular, v_b, length):
    """n beams crossing RAY inside one medium at random t, offsets |u| < 0.07, random
    directions (perpendicular to RAY if asked), closest point at beam parameter v_b."""
    omega = np.array([unit(v) for v in rng.normal(size=(n, 3))])
    if perpendicular:
        omega = np.array([unit(np.cross(RAY, w)) for w in omega])
    side = np.array([unit(np.cross(RAY, w)) for w in omega])
    t = rng.uniform(0.5, 4.0, n)
    u = rng.uniform(-0.07, 0.07, n)
    origin = EYE + t[:, None] * RAY + u[:, None] * side - v_b[:, None] * omega
    return BeamBatch.build(origin, omega, np.full(n, length), np.ones((n, 3)), np.zeros(n),
                           np.zeros(n), np.arange(n))


@pytest.mark.parametrize("kernel", ["box", "epanechnikov"])
def test_bb2d_query_equals_bb2d_beam(media, kernel):
    """In one medium, with no clipping, the two Beam×Beam 2D integrals are the same integral
    (same range 2H, same κ = σt(1 + ω_b·ω_c), same profile), at any angle, pair by pair.
    Where a beam end cuts the kernel they differ pair by pair (bb2d-query trims the range,
    bb2d-beam keeps all of it or none), but for straight-on crossings they agree in
    expectation over where the end falls (to O(σt² r²))."""
    rng = np.random.default_rng(11)
    dirs = np.array([RAY])
    leg = CameraLeg.from_walk(make_walk(1, [(5.0, 0)]), media)
    r = 0.08
    beams = _crossings(rng, 60, False, np.full(60, 1.0), 2.0)
    for j in range(len(beams)):
        one = BeamBatch(beams.data[j:j + 1])
        q = beams2d.bb2d_query(EYE, dirs, leg, one, media, r, kernel)
        b = beams2d.bb2d_beam(EYE, dirs, leg, one, media, r, kernel)
        assert np.all(q > 0)
        assert q == pytest.approx(b, rel=1e-9)
    # Ten straight-on crossings, each with its end swept uniformly through the kernel. They
    # agree in expectation up to the attenuation across the trimmed range, O(σt H²/6) of
    # the sweep's total (≈ 0.4 % here), and exactly as σt → 0.
    thin = prepare(fog_box(**{"medium.0.sigma_a": [0.0] * 3,
                              "medium.0.sigma_s": [1e-6] * 3})).media
    sweep = (np.arange(200) + 0.5) / 200 * 0.2 - 0.1
    for _ in range(10):
        config = np.random.default_rng(int(rng.integers(1 << 30)))
        ends = _crossings(config, 1, True, np.zeros(1), 2.0)
        o, w = ends["origin"][0], ends["direction"][0]
        swept = BeamBatch.build(o[None] - sweep[:, None] * w, np.tile(w, (200, 1)),
                                np.full(200, 2.0), np.ones((200, 3)), np.zeros(200),
                                np.zeros(200), np.arange(200))
        for table, tol in ((media, 1e-2), (thin, 1e-4)):
            leg_t = CameraLeg.from_walk(make_walk(1, [(5.0, 0)]), table)
            q = beams2d.bb2d_query(EYE, dirs, leg_t, swept, table, r, kernel)[0]
            b = beams2d.bb2d_beam(EYE, dirs, leg_t, swept, table, r, kernel)[0]
            assert q == pytest.approx(b, rel=tol)
    one = BeamBatch(ends.data[:1])
    single = (beams2d.bb2d_query(EYE, dirs, leg, one, media, r, kernel),
              beams2d.bb2d_beam(EYE, dirs, leg, one, media, r, kernel))
    assert not np.allclose(*single, rtol=1e-3)


@pytest.mark.parametrize("theta_deg", [90.0, 50.0, 15.0])
@pytest.mark.parametrize("u_over_r", [0.0, 0.4, 0.8])
def test_bb3d_tends_to_bb1d_epanechnikov_as_r_shrinks(media, theta_deg, u_over_r):
    """docs/theory.md §2.6 link: the box-kernel B×B 3D of an infinite beam crossing a ray at θ
    tends to B×B 1D with the Epanechnikov kernel as r → 0 (the ratio → 1 like O(σt r))."""
    dirs = np.array([RAY])
    walk = make_walk(1, [(6.0, 0)])
    leg = CameraLeg.from_walk(walk, media)
    side = unit(np.cross(RAY, [0.0, 1.0, 0.0]))
    up = np.cross(side, RAY)
    th = math.radians(theta_deg)
    omega = unit(math.cos(th) * RAY + math.sin(th) * up)
    errors = []
    for r in (1e-2, 1e-3):
        n = unit(np.cross(RAY, omega))
        origin = EYE + 2.0 * RAY + u_over_r * r * n - 50.0 * omega
        beams = one_beam(origin, omega, 100.0)
        b3 = beams3d.bb3d(EYE, dirs, leg, beams, media, r, "box")[0]
        b1 = bb1d.medium_radiance(EYE, dirs, walk, beams, media, r, "epanechnikov")[0]
        errors.append(np.abs(b3 / b1 - 1).max())
    assert errors[1] < 2e-3
    assert errors[1] < errors[0] or errors[0] < 1e-9


# --- the acceleration structure ---------------------------------------------------------


def _segment_ray_distance(eye, dirs, origin, omega, length):
    """Min distance (R, N) between half-lines eye + t d (t ≥ 0) and segments: the distance
    from a point moving along a segment to a convex set (the half-line) is convex, so a
    ternary search on the segment parameter finds it."""
    def dist(v):  # (R, N)
        p = origin[None] + v[..., None] * omega[None]
        w = p - eye
        t = np.maximum(np.einsum("rnc,rc->rn", w, dirs), 0.0)
        return np.linalg.norm(w - t[..., None] * dirs[:, None], axis=-1)
    lo = np.zeros((len(dirs), len(origin)))
    hi = np.broadcast_to(length, lo.shape).copy()
    for _ in range(80):
        a, b = lo + (hi - lo) / 3, hi - (hi - lo) / 3
        closer = dist(a) < dist(b)
        hi = np.where(closer, b, hi)
        lo = np.where(closer, lo, a)
    return dist(0.5 * (lo + hi))


def test_ray_bins_list_every_pair_within_reach_once():
    rng = np.random.default_rng(2)
    eye = np.array([0.3, -0.2, 1.0])
    forward = unit([0.2, 0.1, -1.0])
    right = unit(np.cross(forward, [0, 1, 0]))
    up = np.cross(right, forward)
    gx, gy = np.meshgrid(np.linspace(-0.4, 0.4, 12), np.linspace(-0.3, 0.3, 9))
    dirs = forward + gx.reshape(-1, 1) * right + gy.reshape(-1, 1) * up
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    bins = RayBins(eye, dirs)
    assert bins.usable
    r = 0.05
    # Points everywhere, including behind the eye and straddling its plane.
    centres = eye + rng.uniform(-3, 3, (3000, 3))
    centres[:50] = eye + rng.normal(scale=0.05, size=(50, 3))
    d = np.linalg.norm(np.cross(centres[None] - eye, dirs[:, None]), axis=2)
    t = np.einsum("nc,rc->rn", centres - eye, dirs)
    dist = np.where(t > 0, d, np.linalg.norm(centres - eye, axis=1)[None])
    want = set(zip(*np.nonzero(dist < r), strict=True))
    got = [(int(a), int(b)) for ra, pa in bins.sphere_pairs(centres, r)
           for a, b in zip(ra, pa, strict=True)]
    assert want <= set(got)
    assert len(got) < 0.25 * len(dirs) * len(centres)  # it does cull
    # Beams: long and short, crossing the eye plane, passing next to the eye.
    n = 400
    origin = eye + rng.uniform(-3, 3, (n, 3))
    omega = np.array([unit(v) for v in rng.normal(size=(n, 3))])
    length = rng.uniform(0.05, 6.0, n)
    origin[:20] = eye + rng.normal(scale=0.1, size=(20, 3)) - 1.0 * omega[:20]
    dist = _segment_ray_distance(eye, dirs, origin, omega, length)
    want = set(zip(*np.nonzero(dist < r), strict=True))
    got = [(int(a), int(b)) for ra, ba in bins.segment_pairs(origin, omega, length, r)
           for a, b in zip(ra, ba, strict=True)]
    assert len(got) == len(set(got))  # each (ray, beam) pair once
    assert want <= set(got)
    assert len(got) < 0.5 * len(dirs) * n


def test_ray_bins_fall_back_to_all_pairs_for_wide_directions():
    rng = np.random.default_rng(4)
    dirs = np.array([unit(v) for v in rng.normal(size=(30, 3))])
    bins = RayBins(np.zeros(3), dirs)
    assert not bins.usable
    pairs = sum(len(r) for r, _ in bins.sphere_pairs(rng.normal(size=(7, 3)), 0.1))
    assert pairs == 30 * 7


def test_grid_and_brute_force_give_the_same_image(media):
    """The estimators through the grid equal the same estimators with every pair tested
    (directions spread wide enough that the grid is off)."""
    rng = np.random.default_rng(8)
    dirs = _random_rays(rng, 20)
    walk = make_walk(len(dirs))
    leg = CameraLeg.from_walk(walk, media)
    beams = _random_beams(rng, dirs, 80)
    wide = np.concatenate([dirs, [[0.0, 0.0, -1.0], [0.0, 0.0, 1.0]]])
    leg_wide = CameraLeg.from_walk(make_walk(len(wide)), media)
    assert RayBins(EYE, dirs).usable and not RayBins(EYE, wide).usable
    for fn in (beams2d.bb2d_query, beams3d.bb3d):
        grid = fn(EYE, dirs, leg, beams, media, 0.08, "box")
        brute = fn(EYE, wide, leg_wide, beams, media, 0.08, "box")[:len(dirs)]
        assert grid == pytest.approx(brute, rel=1e-12, abs=0.0)


# --- registry ---------------------------------------------------------------------------

# Query × Data (blur): the blur dimension D of each radius rule r^D (docs/theory.md §0, §3.1).
BLUR = {"pp3d": 3, "bp2d": 2, "bp3d": 3, "pb3d": 3, "pb2d": 2, "bb3d": 3, "bb2d-query": 2,
        "bb2d-beam": 2, "bb1d": 1}
POINT_DATA = {"pp3d", "bp2d", "bp3d"}


def test_registry_dimension_matches_each_blur():
    assert set(registry.ESTIMATORS) == set(BLUR)
    for name, est in registry.ESTIMATORS.items():
        assert est.dimension == BLUR[name], name
        assert est.needs_points == (name in POINT_DATA), name


@pytest.mark.parametrize("name", list(BLUR))
def test_degenerate_inputs_stay_finite(media, name):
    """No data gives zeros; a beam along a camera ray through the eye (sin θ = 0, looking
    into it at g = 0.3) and a point at the eye give finite, non-negative values."""
    eye, dirs, walk = camera([RAY, unit(RAY + np.array([0.01, 0.0, 0.0]))])
    empty = registry.EstimateInputs(eye, dirs, walk, BeamBatch.empty(),
                                    PointBatch.concatenate([]), media, 0.05, "box",
                                    np.random.default_rng(0))
    assert np.all(registry.get(name).evaluate(empty) == 0.0)
    beams = one_beam(eye + 3.0 * RAY, -RAY, 2.5)
    pts = PointBatch.build((eye + 1e-3 * RAY)[None], -RAY[None], np.ones((1, 3)),
                           np.array([0]), np.array([0]))
    for kernel in ("box", "epanechnikov"):
        x = replace(empty, beams=beams, points=pts, kernel=kernel)
        out = registry.get(name).evaluate(x)
        assert np.all(np.isfinite(out)) and np.all(out >= 0.0)


def test_grid_media_are_refused_by_the_homogeneous_estimators():
    grid = prepare(load_scene(data_folder("scenes") / "smoke_shaft.toml")).media
    eye, dirs, walk = camera()
    x = registry.EstimateInputs(eye, dirs, walk, BeamBatch.empty(), PointBatch.concatenate([]),
                                grid, 0.05, "box", np.random.default_rng(0))
    for name in set(BLUR) - {"bb1d"}:
        with pytest.raises(ValueError, match="homogeneous media only"):
            registry.get(name).evaluate(x)


# --- the analytic scene -----------------------------------------------------------------
#
# With max_bounces = 0 the photons do not depend on g (the phase is sampled only after the
# collision that ends the path), so one set of passes serves both g = 0 and g = 0.6.
#
# Budgets, from the measured scatter of one pass's image mean (r = 0.05, 16×16): beam data
# 2.8 % (g = 0) and 7.8 % (g = 0.6) per 20k light paths; point data 8.3 % and 25 % per 100k
# light paths (84k photons), i.e. points need ~40× the photons of beams for the same error.
# At g = 0.6 the forward peak is seen through beams and photons that pass next to the eye;
# each covers the whole image in one pass, so g = 0.6 needs about eight times the data of
# g = 0. It gets an 8×8 film (a quarter of the rays, the same 4×4-pixel blocks) and twice
# the beam passes (32 at g = 0 keep the worst 4×4 block ≤ 4.1 % over eight seed sets; 16
# would not: 6.1 % in one). Point data get 8×8-pixel blocks at g = 0 (48 passes: 32 left
# one seed set at 5.0 %), and at g = 0.6, where 3 % would take ~50 M photons, a tolerance
# of about three times their standard error; the closed forms and limits above are the
# exact checks, these runs check the whole chain (photon power, σs, phase convention,
# transmittance through the walk, radius schedule) end to end.

BEAM_PATHS, POINT_PATHS = 20_000, 100_000
FEW, MANY = 8, 32  # beam passes at g = 0: the rate check (N → 4N) and the accuracy check
FORWARD = 64  # beam passes at g = 0.6
POINT_FEW, POINT_MANY = 12, 48  # point passes, the same at both g


@functools.cache
def _scene(g: float, size: int):
    scene = single_scattering_scene(g)
    return prepare(replace(scene, film=replace(scene.film, width=size, height=size)))


@functools.cache
def _reference(g: float, size: int) -> np.ndarray:
    """The quadrature (600 Gauss–Legendre nodes per ray; computed once per film)."""
    return single_scattering_reference(_scene(g, size), g).reshape(-1, 3)


@pytest.fixture(scope="module")
def shots():
    p = _scene(0.0, 16)
    beams = [shoot_pass(p, i, BEAM_PATHS).beams for i in range(1, max(MANY, FORWARD) + 1)]
    pts = [shoot_pass(p, i, POINT_PATHS, store_points=True).points
           for i in range(1, POINT_MANY + 1)]
    return beams, pts


def _run(name: str, g: float, size: int, passes: int, shots, checkpoints=(),
         frozen: bool = False):
    """Average of passes 1..passes of estimator `name` (images (size², 3)) and the averages
    at `checkpoints`; radius and marching offsets as the CPU backend draws them (`frozen`:
    every pass at the first pass's radius)."""
    p = _scene(g, size)
    est = registry.get(name)
    s = p.settings
    frame = trace_camera(p, (0.0, 0.0), shade_surfaces=False)
    beams, pts = shots
    total = np.zeros((size * size, 3))
    at = {}
    for i in range(1, passes + 1):
        x = registry.EstimateInputs(
            p.camera.position, frame.directions, frame.walk,
            beams[i - 1] if not est.needs_points else BeamBatch.empty(),
            pts[i - 1] if est.needs_points else PointBatch.concatenate([]), p.media,
            s.radius if frozen else radius_at(i, s.radius, s.alpha, est.dimension), s.kernel,
            pass_rng(s.seed, i, STREAM_ESTIMATOR))
        total += est.evaluate(x)
        if i in checkpoints:
            at[i] = total / i
    return total / passes, at, _reference(g, size)


def _blocks(img: np.ndarray, size: int, block: int = 4) -> np.ndarray:
    n = size // block
    return img.reshape(n, block, n, block, 3).mean(axis=(1, 3))


# Variance dimension D' of each estimator: per-pass variance ∝ r^-D' (a beam query or beam
# data each integrate one dimension of the kernel exactly; marching adds noise that scales
# the same way because the step is a fixed fraction of r).
VARIANCE_DIMENSION = {"pp3d": 2, "bp2d": 2, "bp3d": 2, "pb3d": 1, "pb2d": 1, "bb3d": 1,
                      "bb2d-query": 1, "bb2d-beam": 1, "bb1d": 1}


def schedule_radius(i: int, alpha: float, dimension: int) -> float:
    """r_i/r_1 from the closed form r_i^D = r_1^D Γ(i+α)/(Γ(1+α)Γ(i+1)) (docs/theory.md §3.1),
    written out here so that the predictions below do not come from the code under test."""
    log_ratio = math.lgamma(i + alpha) - math.lgamma(1.0 + alpha) - math.lgamma(i + 1.0)
    return math.exp(log_ratio / dimension)


def predicted_rmse_ratio(name: str, few: int, many: int, alpha: float = 0.8) -> float:
    """RMSE(many)/RMSE(few) of a noise-dominated progressive average: the passes are
    independent with Var_i ∝ r_i^-D' and r_i^D = r_1^D Γ(i+α)/(Γ(1+α)Γ(i+1)), so
    Var(mean of N) ∝ N^-2 Σ_i (r_i/r_1)^-D' (= N^-α asymptotically when D' = D)."""
    d, dv = BLUR[name], VARIANCE_DIMENSION[name]

    def var(n):
        return sum(schedule_radius(i, alpha, d) ** -dv for i in range(1, n + 1)) / n**2
    return math.sqrt(var(many) / var(few))


def predicted_variance_growth(name: str, few: int, many: int, alpha: float = 0.8) -> float:
    """Mean per-pass variance of passes few+1..many over that of passes 1..few: Var_i ∝
    r_i^-D', so a shrinking radius makes single passes noisier (docs/theory.md §3.3); a radius
    that never shrinks gives 1."""
    d, dv = BLUR[name], VARIANCE_DIMENSION[name]
    w = [schedule_radius(i, alpha, d) ** -dv for i in range(1, many + 1)]
    return (sum(w[few:]) / (many - few)) / (sum(w[:few]) / few)


@pytest.mark.parametrize("name", list(BLUR))
def test_converges_to_quadrature_isotropic(shots, name):
    """g = 0, 16×16: blocks (4×4 pixels for beam data after 32 passes of 20k paths, 8×8 for
    point data after 48 passes of 100k) within 5 % and the image mean within 3 % of the
    quadrature; the RMSE falls from N to 4N passes as the schedule predicts for its blur
    dimension and α: below 1.4× `predicted_rmse_ratio` (and above half of it). The margin
    covers the bias the prediction leaves out (+2–12 %) and the scatter of an RMSE measured
    on one run of 256 pixels (0.45–0.73 for a prediction of 0.53 over eight seed sets of
    bb2d-beam).

    That ratio cannot tell a shrinking radius from a frozen one here: at r = 0.05 the error
    is noise (the image mean is biased by < 0.3 %), and a frozen radius predicts 4^-1/2 =
    0.50, steeper than α = 0.8 (0.53–0.56); measured, bb1d gave 0.40 frozen and 0.48
    shrinking. What does tell them apart is the noise of single passes (docs/theory.md §3.3):
    Var_i ∝ r_i^-D', so passes N+1..4N are `predicted_variance_growth` times noisier than
    passes 1..N (1.11–1.37 by estimator) and a frozen radius gives 1. On one set of shots
    that growth scatters more than the effect: the same beams at a frozen radius gave
    0.73–1.32 over six seed sets (one noisy pass among the first N moves it). So the growth
    is measured against that of the same shots at the frozen radius, which shares their
    passes' noise: it must show at least half of the predicted excess and at most twice it
    (over those six seed sets: 1.09–1.13 for a prediction of 1.107, 1.30–1.41 for 1.352)."""
    points_data = name in POINT_DATA
    few, many = (POINT_FEW, POINT_MANY) if points_data else (FEW, MANY)
    img, at, ref = _run(name, 0.0, 16, many, shots, checkpoints=range(1, many + 1))
    block = 8 if points_data else 4
    blocks = _blocks(img, 16, block) / _blocks(ref, 16, block) - 1.0
    overall = img.mean(axis=0) / ref.mean(axis=0) - 1.0
    assert np.abs(blocks).max() < 0.05, blocks
    assert np.abs(overall).max() < 0.03, overall
    rmse_few = np.sqrt(np.mean((at[few] / ref - 1.0) ** 2))
    rmse_many = np.sqrt(np.mean((img / ref - 1.0) ** 2))
    ratio = rmse_many / rmse_few
    expected = predicted_rmse_ratio(name, few, many)
    assert 0.5 * expected < ratio < 1.4 * expected, (ratio, expected)
    _, frozen, _ = _run(name, 0.0, 16, many, shots, checkpoints=range(1, many + 1),
                        frozen=True)
    growth = _variance_growth(at, ref, few, many) / _variance_growth(frozen, ref, few, many)
    excess = predicted_variance_growth(name, few, many) - 1.0
    assert 1.0 + 0.5 * excess < growth < 1.0 + 2.0 * excess, (growth, 1.0 + excess)


def _variance_growth(at: dict, ref: np.ndarray, few: int, many: int) -> float:
    """Mean squared relative error of single passes few+1..many over that of passes 1..few,
    from the running averages `at` (pass i = i·mean_i − (i−1)·mean_(i−1))."""
    passes = [at[1]] + [i * at[i] - (i - 1) * at[i - 1] for i in range(2, many + 1)]
    mse = np.array([np.mean((p / ref - 1.0) ** 2) for p in passes])
    return mse[few:].mean() / mse[:few].mean()


@pytest.mark.parametrize("name", list(BLUR))
def test_converges_to_quadrature_forward_scattering(shots, name):
    """g = 0.6 on 8×8 (see the budget note above): beam data within 5 % per 4×4 block and
    3 % overall after 64 passes of 20k paths (≤ 3.6 % and ≤ 2.1 % over six seed sets of
    bb2d-beam); point data within 15 % per block and 10 %
    overall after 48 passes of 100k paths (their standard error there is ~3.7 %)."""
    points_data = name in POINT_DATA
    passes = POINT_MANY if points_data else FORWARD
    img, _, ref = _run(name, 0.6, 8, passes, shots)
    blocks = _blocks(img, 8) / _blocks(ref, 8) - 1.0
    overall = img.mean(axis=0) / ref.mean(axis=0) - 1.0
    block_tol, overall_tol = (0.15, 0.10) if points_data else (0.05, 0.03)
    assert np.abs(blocks).max() < block_tol, blocks
    assert np.abs(overall).max() < overall_tol, overall
