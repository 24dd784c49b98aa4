"""Surface photons on the CPU: what the shooter stores (only light that direct lighting cannot
see), that storing them changes no beam, the gather against all pairs, the radius schedule
and settings, and the caustic of a spot light through a mirror against its analytic value."""

from __future__ import annotations

import copy

import numpy as np
import pytest

from beamviz.beams import SurfacePhotonBatch
from beamviz.camera_trace import trace_camera
from beamviz.errors import SceneError
from beamviz.estimators.common import kernel_2d
from beamviz.estimators.surface_photons import photon_radiance
from beamviz.numerics import NORMAL_COS_MIN
from beamviz.plan import plan_for
from beamviz.progressive import radius_at
from beamviz.render import Renderer
from beamviz.render_cpu import CpuBackend
from beamviz.scene.load import scene_from_dict
from beamviz.scene.prepare import SURFACE_RADIUS_FRACTION, prepare
from beamviz.shoot.shooter import shoot_pass
from tests.scenes import FOG_BOX
from tests.surface_photon_scenes import CAUSTIC_BOX, caustic_box, caustic_radiance


def _fog_room(**render):
    """Fog over a floor with a mirror sphere and a glass sphere: every kind of event."""
    data = copy.deepcopy(CAUSTIC_BOX)
    data["render"].update(max_bounces=4, **render)
    data["light"][0].update(direction=[0.3, -1.0, 0.1], cone_angle=40)
    data["medium"] = [{"name": "fog", "type": "homogeneous", "sigma_a": [0.05, 0.05, 0.05],
                       "sigma_s": [0.3, 0.3, 0.3], "g": 0.2,
                       "box": {"min": [-0.9, 0.05, -0.9], "max": [0.9, 1.5, 0.9]}}]
    data["shape"] += [
        {"type": "sphere", "center": [0.3, 0.4, 0.2], "radius": 0.2,
         "material": {"type": "mirror"}},
        {"type": "sphere", "center": [-0.3, 0.4, -0.2], "radius": 0.2,
         "material": {"type": "dielectric", "ior": 1.5}},
    ]
    return scene_from_dict(data)


def test_storing_surface_photons_changes_no_beam_and_no_energy():
    prepared = prepare(_fog_room())
    off = shoot_pass(prepared, 3, 3000)
    on = shoot_pass(prepared, 3, 3000, store_surface_photons=True)
    assert len(off.surface_photons) == 0
    assert len(on.beams) > 0 and len(on.surface_photons) > 0
    np.testing.assert_array_equal(on.beams.data, off.beams.data)
    for name in ("emitted", "absorbed_medium", "absorbed_surface", "escaped", "truncated",
                 "roulette"):
        np.testing.assert_array_equal(getattr(on.ledger, name), getattr(off.ledger, name))
    photons = on.surface_photons
    assert np.all(photons["bounce"] >= 1)  # bounce 0 is the direct term's
    assert np.all(photons["bounce"] <= prepared.settings.max_bounces)
    kind = prepared.surfaces.kind[photons["surface"]]
    assert np.all(kind == 1)  # diffuse surfaces only
    # The normal faces the side the photon came from.
    assert np.all(np.einsum("nc,nc->n", photons["normal"], photons["direction"]) < 0)


def test_direct_light_is_never_stored():
    """A spot straight down on the floor of the room, max_bounces = 1: the floor's light is
    all direct (not stored); the photons are the floor's first bounce, on walls and ceiling
    (a plane cannot light itself), one per path that bounced off the floor and hit them."""
    data = copy.deepcopy(CAUSTIC_BOX)
    data["light"][0].update(direction=[0.0, -1.0, 0.0])
    data["shape"] = data["shape"][:1]
    prepared = prepare(scene_from_dict(data))
    shot = shoot_pass(prepared, 1, 4000, store_surface_photons=True)
    photons = shot.surface_photons
    assert len(photons) > 1000
    assert np.all(photons["bounce"] == 1)
    assert not np.any(photons["normal"][:, 1] > 0.5)  # nothing on the floor (normal +y)
    # Each stored flux is a floor-reflected photon's: albedo × the emitted Φ/N.
    albedo = prepared.surfaces.albedo[0]
    np.testing.assert_allclose(photons["power"], np.tile(albedo * prepared.lights.power[0]
                                                         / 4000, (len(photons), 1)), rtol=1e-12)


def test_caustic_photons_are_all_on_the_floor():
    prepared = prepare(caustic_box())
    shot = shoot_pass(prepared, 1, 5000, store_surface_photons=True)
    photons = shot.surface_photons
    assert len(photons) == 5000  # every path: light -> mirror -> floor, stored once
    assert np.all(photons["bounce"] == 1)
    np.testing.assert_allclose(photons["position"][:, 1], 0.0, atol=prepared.ray_epsilon)
    np.testing.assert_allclose(photons["normal"], np.tile([0.0, 1.0, 0.0], (5000, 1)))


def test_plan_and_counters_without_indirect_light():
    data = copy.deepcopy(CAUSTIC_BOX)
    data["render"]["max_bounces"] = 0
    data["light"][0].update(direction=[0.0, -1.0, 0.0])
    data["shape"] = data["shape"][:1]
    prepared = prepare(scene_from_dict(data))
    plan = plan_for(prepared)
    assert not plan.surface_photons.on and "max_bounces = 0" in plan.surface_photons.why
    renderer = Renderer(prepared, CpuBackend(prepared))
    renderer.run(1)
    c = renderer.counters.values
    assert c["Surface photons/stored"] == 0 and c["Shooter/light paths"] == 0
    assert renderer.image.max() > 0  # the direct term still lights the floor
    fog = plan_for(prepare(scene_from_dict(FOG_BOX)))
    assert not fog.surface_photons.on and "no diffuse surface" in fog.surface_photons.why


def test_plan_turns_surface_photons_on_for_a_mirror_without_medium():
    prepared = prepare(caustic_box())
    plan = plan_for(prepared)
    assert not plan.photon_beams.on and plan.surface_photons.on
    assert "caustics via 1 mirror/dielectric" in plan.surface_photons.why
    renderer = Renderer(prepared, CpuBackend(prepared))
    renderer.run(1)
    assert renderer.counters.values["Surface photons/stored"] == 20000


def test_gather_matches_all_pairs_with_the_normal_test():
    """Photons scattered over the floor and the back wall near their corner (so the normal
    test matters), gathered by the grid and by brute force over every pair."""
    prepared = prepare(caustic_box())
    rng = np.random.default_rng(5)
    n = 3000
    on_wall = rng.random(n) < 0.5
    pos = np.where(on_wall[:, None],
                   np.stack([rng.uniform(-1, 1, n), rng.uniform(0, 0.3, n), np.full(n, -1.0)], 1),
                   np.stack([rng.uniform(-1, 1, n), np.zeros(n), rng.uniform(-1, -0.7, n)], 1))
    normal = np.where(on_wall[:, None], [0.0, 0.0, 1.0], [0.0, 1.0, 0.0])
    power = rng.uniform(0.0, 1.0, (n, 3))
    photons = SurfacePhotonBatch.build(pos, normal, -normal, power, np.zeros(n, int),
                                       np.ones(n, int))
    frame = trace_camera(replace_camera(prepared), (0.0, 0.0), shade_surfaces=False)
    cam = replace_camera(prepared).camera
    points = cam.position + frame.directions * frame.walk.end_t[:, None]
    for kernel in ("box", "epanechnikov"):
        radius = 0.08
        got = photon_radiance(prepared, points, frame.walk.end_triangle, frame.directions,
                              photons, radius, kernel)
        tri = frame.walk.end_triangle
        n_tri = prepared.triangle_normal[tri]
        n_view = np.where((np.einsum("nc,nc->n", n_tri, frame.directions) < 0)[:, None],
                          n_tri, -n_tri)
        d2 = ((points[:, None, :] - pos[None]) ** 2).sum(-1)
        same = n_view @ normal.T > NORMAL_COS_MIN
        expected = (kernel_2d(d2, radius, kernel) * same) @ power * (0.5 / np.pi)
        assert got.max() > 0
        np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-14)
    assert np.any(same.any(axis=1) & (n_view[:, 2] > 0.5))  # the wall sees wall photons


def replace_camera(prepared):
    """The caustic room seen toward the floor–back-wall corner."""
    data = copy.deepcopy(CAUSTIC_BOX)
    data["camera"].update(position=[0.0, 1.0, 0.5], look_at=[0.0, 0.0, -1.0])
    return prepare(scene_from_dict(data))


def test_surface_radius_schedule_and_default():
    prepared = prepare(caustic_box())
    assert prepared.surface_radius == pytest.approx(SURFACE_RADIUS_FRACTION * prepared.extent)
    renderer = Renderer(prepared, CpuBackend(prepared))
    alpha = prepared.settings.surface_alpha
    assert alpha == 0.75
    for i in (1, 2, 5, 40):
        r_i, r_next = renderer.surface_radius(i), renderer.surface_radius(i + 1)
        assert r_next**2 == pytest.approx(r_i**2 * (i + alpha) / (i + 1), rel=1e-12)
        assert r_i == radius_at(i, prepared.surface_radius, alpha, 2)
    authored = prepare(caustic_box(surface_radius=0.05, surface_alpha=0.5))
    assert authored.surface_radius == 0.05 and authored.settings.surface_alpha == 0.5


@pytest.mark.parametrize(("key", "value", "phrase"), [
    ("surface_radius", 0.0, "> 0"), ("surface_radius", "big", "must be a number"),
    ("surface_alpha", 1.5, "≤ 1"), ("surface_alpha", 0.0, "> 0"),
])
def test_strict_loader_names_the_surface_keys(key, value, phrase):
    data = copy.deepcopy(CAUSTIC_BOX)
    data["render"][key] = value
    with pytest.raises(SceneError) as info:
        scene_from_dict(data)
    assert info.value.key == f"render.{key}", str(info.value)
    assert phrase in str(info.value) and "\n" not in str(info.value)


def test_caustic_matches_the_virtual_spot_light():
    """The caustic on the floor against E = I cos θ / d² of the mirrored spot (see
    tests/surface_photon_scenes.py), as a block mean over the pixels whose floor point S'
    sees within 9° of straight down (the cone is 12°).

    Tolerance. Bias: the interior is 3 (tan 12° − tan 9°) = 0.16 m from the caustic's edge,
    more than r_1 = 0.035 m, so no disc crosses it; inside, a disc average of a smooth E is
    off by r² ∇²E / (8E) (the box kernel; Epanechnikov less), and E ∝ (9 + ρ²)^(-3/2) has
    ∇²E/E = -2/3 m⁻² at the centre, so |bias| ≤ r_1²/12 ≈ 1e-4. Noise: every photon carries the
    same flux Φ/N, so the block mean is (ρ/π) Φ/N times a weighted count of the M photons
    that fall in the block's footprint; it is Poisson-like with relative deviation 1/√M, and
    the perspective weighting of the pixels (their footprints vary by < 30% over the block)
    raises that by under 5%. The test allows 5/√M + r_1²/12.
    """
    prepared = prepare(caustic_box())
    renderer = Renderer(prepared, CpuBackend(prepared))
    passes = renderer.run(prepared.settings.passes)
    frame = trace_camera(prepared, (0.0, 0.0), shade_surfaces=False)
    points = prepared.camera.position + frame.directions * frame.walk.end_t[:, None]
    expected, interior = caustic_radiance(points, inner_angle=9.0)
    got = renderer.image.reshape(-1, 3)
    assert interior.sum() > 150
    # Photons that land in the interior's footprint (seen from S' within 9°), all passes.
    m_photons = 0
    for i in range(1, passes + 1):
        pos = shoot_pass(prepared, i, store_surface_photons=True).surface_photons["position"]
        d = pos - np.array([0.0, 3.0, 0.0])
        m_photons += int(np.sum(-d[:, 1] / np.linalg.norm(d, axis=1) >= np.cos(np.radians(9))))
    r1 = prepared.surface_radius
    tolerance = 5.0 / np.sqrt(m_photons) + r1**2 / 12.0
    for ch in range(3):
        ratio = got[interior, ch].mean() / expected[interior].mean()
        assert abs(ratio - 1.0) < tolerance, (ratio, tolerance, m_photons)
    # Outside the caustic (beyond its edge by more than r_1) the floor is black.
    _, cone = caustic_radiance(points, inner_angle=12.0)
    far = (np.abs(points[:, 1]) < 1e-5) & ~cone & (np.hypot(points[:, 0], points[:, 2]) > 0.7)
    assert far.sum() > 50 and np.all(got[far] == 0.0)
