"""The beamviz → Mitsuba conversion: what it refuses, the depth it picks, the camera's rays,
and (rendered by both) direct light from spot and point lights on an asymmetric scene.

Direct light is nearly deterministic in both renderers, so these comparisons are tight: they
pin the spot's intensity convention (Mitsuba `intensity` = beamviz Φ/(2π(1 − cos θ)), hard
edge from beam_width = cutoff_angle), the point light's Φ/4π, two-sided diffuse surfaces, and
the image orientation (a mirrored or flipped image fails by tens of percent).
"""

from __future__ import annotations

import numpy as np
import pytest

from beamviz.accuracy import metrics
from beamviz.accuracy.mitsuba_scene import (
    UnsupportedFeatureError,
    convert,
    mitsuba_max_depth,
    surface_pixels,
)
from beamviz.accuracy.reference import render_spec
from beamviz.raycast import MISS
from beamviz.scene.prepare import prepare
from tests.reference import scenes
from tests.reference.agreement import compare, render_beamviz


def test_max_depth_counts_the_camera_side_interaction():
    # max_bounces = 0: single scattering and direct light = Mitsuba's "direct only" depth 2.
    assert mitsuba_max_depth(0) == 2
    assert mitsuba_max_depth(4) == 6
    spec = convert(prepare(scenes.build(scenes.SPOT_MULTIPLE)))
    assert spec.scene["integrator"] == {"type": "volpath", "max_depth": 6}


def test_grid_density_reads_the_same_field(mi, tmp_path):
    """Mitsuba's `gridvolume` (trilinear, [z, y, x] data on the grid's box) returns beamviz's
    density at any point: voxel centres, clamping at the faces and the axis order all agree
    (a transposed grid or a half-voxel shift is off by tens of percent)."""
    prepared = prepare(scenes.build(scenes.SPOT_INTO_SMOKE))
    spec = convert(prepared)
    medium = spec.scene["medium0"]
    assert medium["type"] == "heterogeneous"
    volume = mi.load_dict(spec.to_dict(tmp_path)["medium0"]["sigma_t"])
    lo, hi = prepared.media.grid_min[0], prepared.media.grid_max[0]
    points = lo + np.random.default_rng(1).random((300, 3)) * (hi - lo)
    points[:20, 0] = lo[0] + 1e-4  # next to a face: the clamped edge voxels
    theirs = []
    for p in points:
        it = mi.Interaction3f()
        it.p = mi.ScalarPoint3f(*p)
        theirs.append(volume.eval_1(it))
    ours = prepared.media.density(0, points)
    assert np.max(np.abs(np.array(theirs) - ours)) < 1e-5 * max(float(ours.max()), 1.0)
    st = prepared.scene.media[0].sigma_a[0] + prepared.scene.media[0].sigma_s[0]
    assert medium["scale"] == pytest.approx(st)


def test_refuses_directional_light_naming_it():
    scene = scenes.build(scenes.DIRECT_ASYMMETRIC, **{"light.1": {
        "type": "directional", "direction": [0.0, -1.0, 0.0], "irradiance": 1.0,
        "aperture": {"center": [0.0, 2.0, 0.0], "radius": 0.5}}})
    with pytest.raises(UnsupportedFeatureError, match=r"light\[1\]: a directional light with an "
                                                 r"aperture has no exact Mitsuba equivalent"):
        convert(prepare(scene))


def test_refuses_specular_surfaces_with_multiple_bounces_unless_allowed():
    scene = scenes.build(scenes.SPOT_INTO_FOG, **{"render.max_bounces": 2,
                                                  "render.camera_depth": 0,
                                                  "shape.1.material": {"type": "mirror"}})
    prepared = prepare(scene)
    with pytest.raises(UnsupportedFeatureError, match=r"shape\[1\]: a mirror surface with "
                                                 r"max_bounces = 2"):
        convert(prepared)
    spec = convert(prepared, allow_mismatch=True)
    # Only the mirror: indirect light on the diffuse floor is in both renderers.
    assert [n[:18] for n in spec.notes] == ["shape[1]: a mirror"]
    # With single scattering the same scene is exact.
    assert convert(prepare(scenes.build(scenes.SPOT_INTO_FOG, **{
        "shape.1.material": {"type": "mirror"}, "render.camera_depth": 0}))).notes == ()


def test_refuses_a_mirror_the_camera_sees_through_camera_paths_unless_allowed():
    """beamviz's camera paths count their specular events apart from the light path's;
    Mitsuba's one max_depth cannot hold the same paths, so such a scene is refused."""
    prepared = prepare(scenes.build(scenes.SPOT_INTO_FOG, **{
        "shape.1.material": {"type": "mirror"}}))
    with pytest.raises(UnsupportedFeatureError, match=r"render\.camera_depth: the camera sees "
                                                 r"mirror/dielectric surfaces"):
        convert(prepared)
    notes = convert(prepared, allow_mismatch=True).notes
    assert len(notes) == 1 and "camera_depth = 8" in notes[0]


def test_spot_and_medium_parameters():
    spec = convert(prepare(scenes.build(scenes.SPOT_INTO_FOG)))
    spot = spec.scene["light0"]
    assert spot["beam_width"] == spot["cutoff_angle"] == 25.0
    expected = np.array([30.0, 25.0, 20.0]) / (2 * np.pi * (1 - np.cos(np.radians(25.0))))
    np.testing.assert_allclose(spot["intensity"]["value"], expected, rtol=1e-12)
    fog = spec.scene["medium0"]
    # σt is written relative to its largest channel (Mitsuba's RGB must be ≤ 1) times scale.
    np.testing.assert_allclose(np.array(fog["sigma_t"]["value"]) * fog["scale"],
                               [0.55, 0.45, 0.35], rtol=1e-12)
    np.testing.assert_allclose(fog["albedo"]["value"], [0.5 / 0.55, 0.4 / 0.45, 0.3 / 0.35])
    assert fog["phase"] == {"type": "hg", "g": 0.5}
    # The floor stands in the fog: both its sides name it, or Mitsuba's paths leaving it
    # would continue in vacuum.
    floor = spec.scene["shape0"]
    assert floor["interior"] == floor["exterior"] == {"type": "ref", "id": "medium0"}
    assert spec.scene["medium0_box"]["bsdf"] == {"type": "null"}


def test_fingerprint_follows_what_changes_the_reference():
    base = convert(prepare(scenes.build(scenes.SPOT_INTO_FOG))).fingerprint()
    same = convert(prepare(scenes.build(scenes.SPOT_INTO_FOG, **{
        "render.alpha": 0.5, "render.radius": 0.1, "render.passes": 3}))).fingerprint()
    other = convert(prepare(scenes.build(scenes.SPOT_INTO_FOG, **{
        "medium.0.g": 0.4}))).fingerprint()
    assert base == same != other


def test_camera_rays_match_pixel_for_pixel(mi, tmp_path):
    """Mitsuba's ray through each pixel centre is beamviz's (orientation and handedness)."""
    prepared = prepare(scenes.build(scenes.DIRECT_ASYMMETRIC))
    sensor = convert(prepared).load(tmp_path).sensors()[0]
    cam = prepared.camera
    ours = cam.pixel_directions().reshape(cam.height, cam.width, 3)
    for i in (0, 7, cam.height - 1):
        for j in (0, 12, cam.width - 1):
            ray, _ = sensor.sample_ray(0.0, 0.5, mi.Point2f((j + 0.5) / cam.width,
                                                            (i + 0.5) / cam.height),
                                       mi.Point2f(0.5, 0.5))
            np.testing.assert_allclose(np.array(ray.d), ours[i, j], atol=1e-6)


def _analytic_spot_floor(prepared, pixels, sub: int = 8) -> np.ndarray:
    """Pixel-averaged radiance (len(pixels), 3) of the bare floor (albedo ρ, y = 0) lit by
    light 0 (the spot) alone: ρ/π · I cos θ / d² inside the cone, from sub × sub rays per
    pixel. Only pixels whose every sub-ray hits the floor unshadowed are valid (checked)."""
    cam = prepared.camera
    spot = prepared.scene.lights[0]
    albedo = np.asarray(prepared.scene.shapes[0].material.albedo)
    pos = np.asarray(spot.position, float)
    axis = np.asarray(spot.direction, float) / np.linalg.norm(spot.direction)
    cos_max = np.cos(np.radians(spot.cone_angle))
    intensity = np.asarray(spot.power) / (2 * np.pi * (1 - cos_max))
    out = np.zeros((len(pixels), 3))
    offsets = (np.arange(sub) + 0.5) / sub - 0.5
    for dy in offsets:
        for dx in offsets:
            dirs = cam.pixel_directions((dx, dy)).reshape(cam.height, cam.width, 3)
            d = np.array([dirs[i, j] for i, j in pixels])
            t = -cam.position[1] / d[:, 1]
            x = cam.position + t[:, None] * d
            _, tri = prepared.engine.intersect(np.broadcast_to(cam.position, d.shape), d)
            assert np.all(prepared.triangle_surface[tri] == 0), "sub-ray misses the floor"
            to_light = pos - x
            dist = np.linalg.norm(to_light, axis=1)
            wl = to_light / dist[:, None]
            _, blocker = prepared.engine.intersect(x + 1e-6 * wl, wl, dist - 1e-5)
            assert np.all(blocker == MISS), "pixel in a shadow"
            inside = (-wl @ axis) >= cos_max
            out += (albedo / np.pi * intensity[None] * (wl[:, 1] / dist**2 * inside)[:, None])
    return out / sub**2


@pytest.mark.parametrize("lens", [None, (0.15, 3.0)], ids=["pinhole", "thin-lens"])
def test_direct_light_agrees_and_orientation_is_right(mi, lens):
    """With a thin lens (radius 0.15 m, focus 3 m: the near blocks are sharp, the floor's far
    edge blurred) both sample the lens disk uniformly and focus on the same plane."""
    lens_keys = {} if lens is None else {"camera.lens_radius": lens[0],
                                         "camera.focus_distance": lens[1]}
    prepared = prepare(scenes.build(scenes.DIRECT_ASYMMETRIC, **lens_keys))
    spec = convert(prepared)
    assert spec.scene["sensor"]["type"] == ("perspective" if lens is None else "thinlens")
    ref = render_spec(spec, spp=4096, seed=11)
    from beamviz.render_cpu import CpuBackend

    run, _ = render_beamviz(prepared, CpuBackend(prepared), passes=512, block=4)
    a = compare(run, ref)
    print(a.describe())
    # Measured: mean diff < 0.07 % (0.26 % with the lens), block |z| max 1.5 (1.3); the jitter
    # offsets leave edge pixels a few percent off, which the block means average out.
    assert np.all(np.abs(a.mean_rel_diff) < 0.005), a.describe()
    assert a.block_z_max < a.block_z_limit, a.describe()
    assert a.block_rel_rmse < 0.01, a.describe()
    # Mirrored or upside-down images are far off: the comparison sees orientation.
    for flipped in (run.image[:, ::-1], run.image[::-1]):
        assert metrics.block_rel_rmse(flipped, ref.image, 4) > 0.3
    assert surface_pixels(prepared).sum() > 0.25 * prepared.camera.width * prepared.camera.height


def test_spot_intensity_matches_the_closed_form(mi):
    """Spot alone on the bare floor around its axis: both renderers give ρ/π · I cos/d² with
    I = Φ/(2π(1 − cos θ)) (Mitsuba's spot reads `intensity` as exactly that)."""
    prepared = prepare(scenes.build(scenes.DIRECT_ASYMMETRIC, **{"light.1.power": 0.0}))
    ref = render_spec(convert(prepared), spp=4096, seed=5)
    cam = prepared.camera
    # The pixels around where the spot's axis meets the floor.
    spot = prepared.scene.lights[0]
    axis = np.asarray(spot.direction) / np.linalg.norm(spot.direction)
    hit = np.asarray(spot.position) + axis * (-spot.position[1] / axis[1])
    view = hit - cam.position
    x = view @ cam.right / (view @ cam.forward) / (cam.tan_half_fov * cam.aspect)
    y = view @ cam.up / (view @ cam.forward) / cam.tan_half_fov
    j0, i0 = int((x + 1) / 2 * cam.width), int((1 - y) / 2 * cam.height)
    pixels = [(i, j) for i in range(i0 - 1, i0 + 2) for j in range(j0 - 1, j0 + 2)]
    truth = _analytic_spot_floor(prepared, pixels).sum(axis=0)
    mitsuba = np.array([ref.image[i, j] for i, j in pixels]).sum(axis=0)
    from beamviz.render_cpu import CpuBackend

    run, _ = render_beamviz(prepared, CpuBackend(prepared), passes=256)
    ours = np.array([run.image[i, j] for i, j in pixels]).sum(axis=0)
    # Mitsuba's 9 pixels at 4096 spp carry ~0.3 % noise; beamviz's jitter ~0.2 %.
    np.testing.assert_allclose(mitsuba, truth, rtol=0.01)
    np.testing.assert_allclose(ours, truth, rtol=0.01)
