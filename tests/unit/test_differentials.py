"""Adaptive beam widths (shoot/differentials.py, the differential rules of shoot/kernels.py,
bb1d's per-beam radii), each checked against an independent answer: the closed-form footprint
of a light's cone or aperture, the mirror image of a point light, finite differences of
textbook ray-plane intersection and Snell refraction, and a Beam×Beam 1D pair by hand.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from beamviz.estimators import bb1d
from beamviz.progressive import relative_widths
from beamviz.scene.prepare import prepare
from beamviz.shoot import kernels
from beamviz.shoot.shooter import shoot_pass
from beamviz.tracing import walk
from tests.scenes import fog_box

WIDE = {"render.beam_width": "adaptive", "render.beam_width_min": 1e-6,
        "render.beam_width_max": 10.0}  # a clamp that never acts


def _widths_along(beams, v):
    return beams["width"][:, 0] + (beams["width"][:, 1] - beams["width"][:, 0]) * v


def test_spot_light_beams_are_cones_of_one_paths_solid_angle():
    """Each path's share of the cone's solid angle Ω = 2π(1 - cos θ) is a disc of radius
    v √(Ω/(π N)) at distance v from the apex (one light: p = 1)."""
    n, angle = 3000, math.radians(25.0)
    scene = fog_box(**WIDE, **{"light.0": {"type": "spot", "position": [0.0, 0.0, 0.0],
                                           "direction": [0.0, -1.0, 0.0], "cone_angle": 25.0,
                                           "power": [5.0, 5.0, 5.0]}})
    beams = shoot_pass(prepare(scene), 1, n).beams
    assert len(beams) == n  # single scattering: one beam per path, from the apex
    spread = math.sqrt(2 * math.pi * (1 - math.cos(angle)) / (math.pi * n))
    np.testing.assert_allclose(beams["width"][:, 0], 1e-6)  # the apex, clamped at r_min
    np.testing.assert_allclose(beams["width"][:, 1], spread * beams["length"], rtol=1e-9)


def test_directional_light_beams_are_cylinders_of_one_paths_aperture_share():
    n, radius = 2000, 1.5
    scene = fog_box(**WIDE, **{"light.0": {
        "type": "directional", "direction": [0.0, -1.0, 0.0], "irradiance": [1.0, 1.0, 1.0],
        "aperture": {"center": [0.0, 3.9, 0.0], "radius": radius}}})
    beams = shoot_pass(prepare(scene), 1, n).beams
    expected = math.sqrt(math.pi * radius**2 / (math.pi * n))  # = R / √N
    np.testing.assert_allclose(beams["width"], expected, rtol=1e-9)


def test_the_clamp_and_the_fallback_after_a_medium_collision():
    """Widths stay in [r_min, r_max]; beams after a medium collision have r_1."""
    scene = fog_box(**{"render.beam_width": "adaptive", "render.max_bounces": 3,
                       "render.beam_width_min": 0.02, "render.beam_width_max": 0.06})
    beams = shoot_pass(prepare(scene), 1, 2000).beams
    first, later = beams["bounce"] == 0, beams["bounce"] > 0
    assert later.any() and first.any()
    assert beams["width"][first].min() == 0.02 and beams["width"][first].max() == 0.06
    np.testing.assert_array_equal(beams["width"][later], 0.05)  # render.radius


def test_a_mirror_keeps_the_cone_of_the_light_s_mirror_image():
    """A point light above a plane mirror: the reflected beam is the cone from the light's
    mirror image, so its width at v is √(4π/(πN)) (d + v), d the unfolded distance."""
    n = 500
    scene = fog_box(**WIDE, **{
        "light.0.position": [0.0, 1.0, 0.0],
        "render.max_bounces": 1,
        # σt = 1e-6/m: no path collides in the medium, so bounce 1 is the mirror.
        "medium.0.sigma_a": [0.0, 0.0, 0.0], "medium.0.sigma_s": [1e-6, 1e-6, 1e-6],
        "shape": [{"type": "quad", "center": [0.0, -1.0, 0.0], "normal": [0.0, 1.0, 0.0],
                   "size": [40.0, 40.0], "material": {"type": "mirror"}}]})
    beams = shoot_pass(prepare(scene), 1, n).beams
    reflected = beams["bounce"] == 1
    assert reflected.sum() > 0.2 * n  # those that hit the mirror inside the fog
    hit = beams["origin"][reflected] * [1.0, 0.0, 1.0] - [0.0, 1.0, 0.0]
    image = np.array([0.0, -3.0, 0.0])  # the light mirrored in the plane y = -1
    unfolded = np.linalg.norm(hit - image, axis=1)
    spread = math.sqrt(4.0 / n)
    np.testing.assert_allclose(beams["width"][reflected, 0], spread * unfolded, rtol=1e-6)
    np.testing.assert_allclose(beams["width"][reflected, 1],
                               spread * (unfolded + beams["length"][reflected]), rtol=1e-6)


def _refract(d, e, eta):
    """Snell refraction of unit d at a plane with unit normal e facing d (d·e < 0)."""
    cos_i = -d @ e
    cos_t = math.sqrt(1 - eta**2 * (1 - cos_i**2))
    return eta * d + (eta * cos_i - cos_t) * e


def _plane_hit(p, d, n, c):
    """Intersection of the ray p + t d with the plane n·x = c."""
    return p + (c - p @ n) / (d @ n) * d


@pytest.mark.parametrize("eta", [1 / 1.5, 1.33])
def test_transfer_and_refraction_match_finite_differences(eta):
    """Igehy's transfer and refraction (kernels._transfer, _refract_differentials) equal
    central differences of the exact intersection and refraction of perturbed rays."""
    rng = np.random.default_rng(3)
    e = np.array([0.2, 1.0, -0.1])
    e /= np.linalg.norm(e)
    d = np.array([0.3, -1.0, 0.25])
    d /= np.linalg.norm(d)
    p = np.array([0.1, 2.0, -0.3])
    c = 0.4  # plane e·x = c
    dp, dd = rng.normal(size=(2, 3)), rng.normal(size=(2, 3))
    dd -= np.outer(dd @ d, d)  # direction differentials of a unit direction: ⟂ d
    h = 1e-6

    def perturbed(k, s):
        ds = d + s * dd[k]
        ds /= np.linalg.norm(ds)
        return p + s * dp[k], ds

    diff = np.zeros((1, 12))
    diff[0, 0:3], diff[0, 3:6], diff[0, 6:9], diff[0, 9:12] = dp[0], dp[1], dd[0], dd[1]
    t = (c - p @ e) / (d @ e)
    kernels._transfer(diff, 0, t, *d, *e)
    cos_i = -d @ e
    cos_t = math.sqrt(1 - eta**2 * (1 - cos_i**2))
    kernels._refract_differentials(diff, 0, eta, cos_i, cos_t, *e)
    for k in range(2):
        (p1, d1), (p0, d0) = perturbed(k, h), perturbed(k, -h)
        hit_rate = (_plane_hit(p1, d1, e, c) - _plane_hit(p0, d0, e, c)) / (2 * h)
        turn_rate = (_refract(d1, e, eta) - _refract(d0, e, eta)) / (2 * h)
        np.testing.assert_allclose(diff[0, 3 * k:3 * k + 3], hit_rate, atol=1e-6)
        np.testing.assert_allclose(diff[0, 6 + 3 * k:9 + 3 * k], turn_rate, atol=1e-6)


def test_adaptive_widths_are_the_same_for_any_thread_count():
    scene = fog_box(**{"render.beam_width": "adaptive", "render.max_bounces": 4,
                       "shape": [{"type": "sphere", "center": [0.0, -1.0, 0.0], "radius": 0.6,
                                  "material": {"type": "dielectric", "ior": 1.5}}]})
    prepared = prepare(scene)
    runs = [shoot_pass(prepared, 2, 20000, threads=t).beams for t in (1, 3)]
    assert np.unique(runs[0]["width"]).size > 100
    assert runs[0].data.tobytes() == runs[1].data.tobytes()


def _one_beam_scene():
    return prepare(fog_box(**{"film.width": 1, "film.height": 1, "render.jitter": False,
                              "render.beam_width": "adaptive"}))


def test_bb1d_takes_the_radius_at_the_blur_point():
    """A beam crossing the camera ray at right angles at v_b, offset u from it: the box
    estimate is σs f Φ e^{-σt (t_b + v_b)} / (2 r(v_b)) with r linear in v between the
    beam's two widths, and zero once u > r(v_b)."""
    prepared = _one_beam_scene()
    eye, direction = np.array([0.0, 0.0, 3.0]), np.array([[0.0, 0.0, -1.0]])
    rays = walk(prepared, eye[None], direction, np.zeros(1, int))
    length, v_b, t_b = 2.0, 0.5, 3.0
    sigma_s, sigma_t = 0.4, 0.5
    f = 1 / (4 * math.pi)
    for u, expect_lit in ((0.01, True), (0.035, False)):
        beams = _beam(origin=[-v_b, u, 0.0], direction=[1.0, 0.0, 0.0], length=length,
                      width=[0.02, 0.06])  # r(v_b) = 0.03
        got = bb1d.medium_radiance(eye, direction, rays, beams, prepared.media, 0.05,
                                   widths=beams["width"] / 0.05)
        r = 0.02 + 0.04 * v_b / length
        expected = sigma_s * f * math.exp(-sigma_t * (t_b + v_b)) / (2 * r) if expect_lit else 0
        np.testing.assert_allclose(got[0], expected, rtol=1e-12)


def _beam(*, origin, direction, length, width):
    from beamviz.beams import BeamBatch

    return BeamBatch.build(np.array([origin], float), np.array([direction], float),
                           np.array([length]), np.ones((1, 3)), np.zeros(1, int),
                           np.zeros(1, int), np.zeros(1, int), np.array([width], float))


def test_fixed_widths_are_none_and_adaptive_ones_relative_to_r1():
    scene = fog_box(**{"render.beam_width": "adaptive"})
    prepared = prepare(scene)
    beams = shoot_pass(prepared, 1, 100).beams
    np.testing.assert_array_equal(relative_widths(beams, prepared.settings),
                                  beams["width"] / 0.05)
    fixed = replace(prepared.settings, beam_width="fixed")
    assert relative_widths(beams, fixed) is None


def test_adaptive_widths_change_nothing_but_the_widths():
    scene = fog_box(**{"render.max_bounces": 4,
                       "shape": [{"type": "sphere", "center": [0.0, -1.0, 0.0], "radius": 0.6,
                                  "material": {"type": "dielectric", "ior": 1.5}}]})
    fixed = shoot_pass(prepare(scene), 3, 3000).beams
    adaptive = shoot_pass(prepare(replace(scene, render=replace(
        scene.render, beam_width="adaptive"))), 3, 3000).beams
    np.testing.assert_array_equal(fixed["width"], 0.05)
    for name in fixed.data.dtype.names:
        if name != "width":
            np.testing.assert_array_equal(fixed[name], adaptive[name], err_msg=name)
