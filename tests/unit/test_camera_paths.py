"""Specular camera paths (beamviz/camera_paths.py, docs/theory.md §12) against independent answers:
a mirror in fog against the single-scattering quadrature along the reflected path, and two
invariants (a dielectric of ior 1 is invisible; a mirror shows the mirrored camera's view);
the spatial index for rays that share no eye lists every pair the eye's index does."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from beamviz.beams import BeamBatch
from beamviz.camera_paths import trace_paths
from beamviz.camera_trace import trace_camera
from beamviz.estimators import bb1d
from beamviz.plan import plan_for
from beamviz.render import Renderer, shoot_for_pass
from beamviz.render_cpu import CpuBackend
from beamviz.scene.load import SceneError
from beamviz.scene.prepare import prepare
from tests.analytic import ray_box_exit, single_scattering_point_light
from tests.scenes import FOG_BOX, build, with_changes

MIRROR_Z = -2.0
MIRROR = {"type": "quad", "center": [0.0, 0.0, MIRROR_Z], "normal": [0.0, 0.0, 1.0],
          "size": [2.0, 2.0], "material": {"type": "mirror"}}
BOX = ((-4.0,) * 3, (4.0,) * 3)


def mirror_scene(**changes):
    """A thin fog box (single scattering) with a 2 m mirror 4 m in front of the camera and
    the point light behind the camera: about half the pixels see the fog through the mirror
    (most of their light comes back along the reflected leg), the rest past it."""
    return build({**FOG_BOX, "shape": [MIRROR]}, **{
        "camera.position": [0.3, 0.2, 2.0], "light.0.position": [-1.0, 0.0, 2.5],
        "medium.0.g": 0.4, "medium.0.sigma_a": [0.02, 0.02, 0.02],
        "medium.0.sigma_s": [0.15, 0.12, 0.1], "render.beams_per_pass": 10000, **changes})


def mirror_reference(prepared):
    """Quadrature of single scattering along each pixel's path: eye to the mirror, then the
    reflected ray to the box, attenuated by the first leg (the light and every path point
    lie in front of the mirror, so nothing is shadowed)."""
    cam = prepared.camera
    dirs = cam.pixel_directions()
    eye, media = cam.position, prepared.media
    light = (prepared.lights.position[0], prepared.lights.intensity[0], media.sigma_s[0],
             media.sigma_t[0], media.g[0])
    t_m = (MIRROR_Z - eye[2]) / dirs[:, 2]
    hit = eye + t_m[:, None] * dirs
    on = np.all(np.abs(hit[:, :2]) < 1.0, axis=1)
    ends = np.where(on, t_m, ray_box_exit(eye, dirs, *BOX))
    out = single_scattering_point_light(eye, dirs, ends, *light)
    for k in np.flatnonzero(on):
        wr = dirs[k:k + 1] * np.array([1.0, 1.0, -1.0])
        s = ray_box_exit(hit[k], wr, *BOX)
        out[k] += (np.exp(-media.sigma_t[0] * t_m[k])
                   * single_scattering_point_light(hit[k], wr, s, *light)[0])
    return out.reshape(cam.height, cam.width, 3), on.reshape(cam.height, cam.width)


def test_mirror_in_fog_matches_quadrature_along_the_reflected_path():
    prepared = prepare(mirror_scene())
    ref, on = mirror_reference(prepared)
    renderer = Renderer(prepared, CpuBackend(prepared))
    renderer.run(8)
    img = renderer.image
    # The pixels past the mirror are the primary estimate, checked in test_single_scattering.
    seen = img[on].mean(axis=0) / ref[on].mean(axis=0) - 1.0
    assert np.abs(seen).max() < 0.02, seen
    blocks = np.abs(img[on] / ref[on] - 1.0).mean()
    assert blocks < 0.06, blocks  # per pixel: the reflected leg is where it should be
    # Without the camera paths the mirror pixels lose the reflected leg (about 3/4 of their
    # light here), so the check above is far from trivial.
    assert (ref[on] / single_reference_without_mirror(prepared)[on]).mean() > 3.0


def single_reference_without_mirror(prepared):
    cam = prepared.camera
    dirs = cam.pixel_directions()
    media = prepared.media
    t_m = (MIRROR_Z - cam.position[2]) / dirs[:, 2]
    out = single_scattering_point_light(cam.position, dirs, t_m, prepared.lights.position[0],
                                        prepared.lights.intensity[0], media.sigma_s[0],
                                        media.sigma_t[0], media.g[0])
    return out.reshape(cam.height, cam.width, 3)


def _pass_image(prepared, beams: BeamBatch) -> np.ndarray:
    backend = CpuBackend(prepared)
    return backend.render_pass(beams, prepared.settings.radius, (0.0, 0.0), pass_index=3)


# A glass ball (filled with a medium equal to the fog) between the camera and a lit wall.
BALL_SCENE = with_changes({**FOG_BOX, "shape": [
    {"type": "sphere", "center": [0.1, 0.0, 0.0], "radius": 0.7, "interior": "inner",
     "material": {"type": "dielectric", "ior": 1.0}},
    {"type": "quad", "center": [0.0, 0.0, -3.0], "normal": [0.0, 0.0, 1.0], "size": [8.0, 8.0],
     "material": {"type": "diffuse", "albedo": [0.7, 0.6, 0.5]}}]},
    **{"light.0.position": [0.0, 1.2, -1.6], "render.beams_per_pass": 3000})
BALL_SCENE["medium"].append({**BALL_SCENE["medium"][0], "name": "inner"})
BALL_SCENE["medium"][1].pop("box")


def test_dielectric_of_ior_one_is_invisible():
    """Same beams, same pass: the ball of ior 1 (F = 0, straight refraction, no n² factor)
    holding the same fog changes nothing, neither the medium seen through it nor the wall
    behind it (the light sits between ball and wall, so the ball shadows no visible wall)."""
    with_ball = prepare(build(BALL_SCENE))
    without = prepare(build(BALL_SCENE, **{"shape.0": ..., "medium.1": ...}))
    assert plan_for(with_ball).camera_paths.on
    beams = shoot_for_pass(without, 3, needs_points=False).beams
    a = _pass_image(with_ball, beams)
    b = _pass_image(without, beams)
    assert b.min() > 0
    # Equal up to the float32 distances of the ray engine (each segment is cast anew).
    np.testing.assert_allclose(a, b, rtol=1e-6)
    no_paths = prepare(build(BALL_SCENE, **{"render.camera_depth": 0}))
    assert np.abs(_pass_image(no_paths, beams) / b - 1).max() > 0.3  # the ball is in view


def _reflect_z(v, plane: float = 0.0):
    v = np.array(v, float)
    v[..., 2] = 2 * plane - v[..., 2]
    return v


def test_mirror_filling_the_view_shows_the_mirrored_camera():
    """A mirror at z = 0 across the whole fog box: the camera's pass equals, mirrored left
    to right, the pass of the mirrored camera in the box without the mirror whose beams are
    the pass's beams and their mirror images (what the mirror shows)."""
    scene = build({**FOG_BOX, "shape": [{**MIRROR, "center": [0.0, 0.0, 0.0],
                                         "size": [9.0, 9.0]}]},
                  **{"camera.position": [0.4, 0.3, 3.0], "camera.look_at": [0.1, -0.2, 0.0],
                     "light.0.position": [0.5, 0.8, 1.5], "render.radius": 0.02})
    mirrored = build({**FOG_BOX}, **{
        "camera.position": list(_reflect_z([0.4, 0.3, 3.0])),
        "camera.look_at": list(_reflect_z([0.1, -0.2, 0.0])), "render.radius": 0.02})
    p_mirror, p_free = prepare(scene), prepare(mirrored)
    beams = shoot_for_pass(p_mirror, 2, needs_points=False).beams
    assert np.all(beams["origin"][:, 2] >= -1e-9)  # they stop at the mirror
    images = beams.data.copy()
    images["origin"] = _reflect_z(beams["origin"])
    images["direction"] = _reflect_z(beams["direction"])
    both = BeamBatch.concatenate([beams, BeamBatch.from_records(images)])
    a = _pass_image(p_mirror, beams)
    b = _pass_image(p_free, both)[:, ::-1]
    assert (a > 0).mean() > 0.9
    # Only pairs closer than r to the mirror plane differ (a kernel reaching across it).
    assert np.abs(a - b).max() < 0.02 * a.max()
    assert abs(a.mean() / b.mean() - 1) < 2e-3


def test_segment_index_lists_the_pairs_of_the_eye_index():
    """The k-d tree of camera segments (rays with their own origins) gives the same Beam×Beam
    1D as the eye's image-plane bins when every segment starts at the eye."""
    prepared = prepare(mirror_scene(**{"render.beams_per_pass": 2000}))
    beams = shoot_for_pass(prepared, 1, needs_points=False).beams
    frame = trace_camera(prepared, (0.0, 0.0), shade_surfaces=False)
    eye, dirs = prepared.camera.position, frame.directions
    args = (frame.walk, beams, prepared.media, 0.05, "box")
    shared = bb1d.medium_radiance(eye, dirs, *args, parallel_radius=0.08)
    own = bb1d.medium_radiance(np.broadcast_to(eye, dirs.shape).copy(), dirs, *args,
                               parallel_radius=0.08)
    assert shared.min() > 0
    np.testing.assert_allclose(own, shared, rtol=1e-12)


def test_camera_depth_is_validated_and_zero_stops_at_the_mirror():
    with pytest.raises(SceneError, match=r"render\.camera_depth.*must be ≥ 0"):
        mirror_scene(**{"render.camera_depth": -1})
    with pytest.raises(SceneError, match=r"render\.camera_depth.*must be an integer"):
        mirror_scene(**{"render.camera_depth": 1.5})
    off = plan_for(prepare(mirror_scene(**{"render.camera_depth": 0}))).camera_paths
    assert not off.on and "camera_depth = 0" in off.why
    on = plan_for(prepare(mirror_scene())).camera_paths
    assert on.on and "shape[0] (mirror)" in on.why


def test_point_estimators_refuse_camera_paths():
    prepared = prepare(mirror_scene())
    with pytest.raises(ValueError, match="does not follow camera paths"):
        CpuBackend(prepared, "bp2d")
    CpuBackend(prepare(replace(prepared.scene, render=replace(prepared.settings,
                                                              camera_depth=0))), "bp2d")


def _segment_distance(o, d, s, b0, bd, bl):
    """Min distance (P,) between segments o + t d (0 ≤ t ≤ s) and b0 + v bd (0 ≤ v ≤ bl):
    the distance from a point moving along the first to the second (a convex set) is convex
    in t, so a ternary search finds its minimum."""
    def dist(t):
        p = o + d * t[:, None] - b0
        v = np.clip(np.einsum("pc,pc->p", p, bd), 0.0, bl)
        return np.linalg.norm(p - bd * v[:, None], axis=1)
    lo, hi = np.zeros(len(o)), s.copy()
    for _ in range(80):
        a, b = lo + (hi - lo) / 3, hi - (hi - lo) / 3
        closer = dist(a) < dist(b)
        hi, lo = np.where(closer, b, hi), np.where(closer, lo, a)
    return dist(0.5 * (lo + hi))


def test_segment_index_lists_every_close_pair():
    """Random segments and beams (some long, some short, some crossing, infinite rays cut at
    the beams' bounds): every pair closer than r is a candidate, listed once."""
    from beamviz.estimators.spatial import segment_pairs

    rng = np.random.default_rng(4)

    def unit(n):
        v = rng.normal(size=(n, 3))
        return v / np.linalg.norm(v, axis=1, keepdims=True)

    n_rays, n_beams, r = 60, 300, 0.05
    o, d = rng.uniform(-1, 1, (n_rays, 3)), unit(n_rays)
    s = rng.uniform(0.0, 2.0, n_rays)
    s[:5] = np.inf
    b0, bd = rng.uniform(-1, 1, (n_beams, 3)), unit(n_beams)
    bl = rng.uniform(0.01, 1.5, n_beams)
    pairs = [np.stack(chunk, axis=1) for chunk in segment_pairs(o, d, s, b0, bd, bl, r)]
    found = np.concatenate(pairs)
    assert len(np.unique(found, axis=0)) == len(found)
    ray, beam = np.meshgrid(np.arange(n_rays), np.arange(n_beams), indexing="ij")
    ray, beam = ray.ravel(), beam.ravel()
    dist = _segment_distance(o[ray], d[ray], np.minimum(s[ray], 10.0), b0[beam], bd[beam],
                             bl[beam])
    close = {(int(a), int(b)) for a, b in zip(ray[dist < r], beam[dist < r], strict=True)}
    assert len(close) > 20
    assert close <= {(int(a), int(b)) for a, b in found}


def _snell_window_scene():
    """A camera under water (a dielectric box of ior 1.33 filled with clear water) looking
    straight up at its flat top face 1 m above, with a 120° field of view."""
    return prepare(build({
        "film": {"width": 61, "height": 61},
        "camera": {"position": [0.0, 0.0, 0.0], "look_at": [0.0, 1.0, 0.0],
                   "up": [0.0, 0.0, 1.0], "fov": 120},
        "render": {"max_bounces": 0, "camera_depth": 1},
        "light": [{"type": "point", "position": [0.0, 3.0, 0.0], "power": [1.0, 1.0, 1.0]}],
        "medium": [{"name": "water", "type": "homogeneous", "sigma_a": [0.01, 0.01, 0.01],
                    "sigma_s": [0.01, 0.01, 0.01]}],
        "shape": [{"type": "box", "min": [-20.0, -20.0, -20.0], "max": [20.0, 1.0, 20.0],
                   "interior": "water", "material": {"type": "dielectric", "ior": 1.33}}],
    }))


def test_snells_window_and_total_internal_reflection_under_water():
    """From below a flat water surface, rays steeper than the critical angle arcsin(1/1.33)
    leave the water by Snell's law (sin θ_t = 1.33 sin θ_i, radiance scaled by 1.33²) with
    probability 1 - F, and every ray beyond it is reflected back down (total internal
    reflection): Snell's window. Fresnel's R at normal incidence is ((n - 1)/(n + 1))²."""
    prepared = _snell_window_scene()
    frame = trace_camera(prepared, (0.0, 0.0), shade_surfaces=False)
    up = frame.directions[:, 1]
    on_top = np.isclose(frame.walk.end_t * up, 1.0, atol=1e-4)  # the top face, 1 m above
    cos_i = up
    sin_i = np.sqrt(1.0 - cos_i**2)
    critical = 1.0 / 1.33
    inside, beyond = on_top & (sin_i < critical - 0.02), on_top & (sin_i > critical + 0.02)
    assert inside.sum() > 100 and beyond.sum() > 100  # the window and its rim are in view
    refracted = np.zeros(len(up))
    trials = 60
    for seed in range(trials):
        (seg,) = trace_paths(prepared, prepared.camera.position, frame.directions, frame.walk,
                             frame.grid_depth, np.random.default_rng(seed))
        leaving = seg.directions[:, 1] > 0
        pixel = seg.pixel[leaving]
        refracted[pixel] += 1
        # Snell's law and the n² radiance factor for every ray that leaves the water.
        sin_t = np.sqrt(1.0 - seg.directions[leaving, 1] ** 2)
        np.testing.assert_allclose(sin_t, 1.33 * sin_i[pixel], atol=1e-9)
        np.testing.assert_allclose(seg.weight[leaving] / seg.weight[leaving].max(),
                                   1.0, rtol=0, atol=0.05)  # 1.33² × Tr ≈ 1.33² everywhere
        assert np.all(seg.weight[leaving] > 1.33**2 * 0.95)
        # Beyond the critical angle every ray is reflected, whatever the draw.
        assert not np.any(np.isin(pixel, np.flatnonzero(beyond)))
    # Near the zenith the refracted share is 1 - R(0) = 1 - ((0.33)/(2.33))² ≈ 0.980.
    zenith = on_top & (sin_i < 0.2)
    share = refracted[zenith].sum() / (trials * zenith.sum())
    expected = 1.0 - (0.33 / 2.33) ** 2
    assert abs(share - expected) < 4 * np.sqrt(expected * (1 - expected) / (trials * zenith.sum()))


def _absorbing_mirror_room(folder, medium_type: str, sigma_a: float):
    """An absorbing medium (no scattering) filling the box, a mirror 2 m ahead of the
    camera and a lit diffuse wall behind it, which the camera sees only in the mirror."""
    data = with_changes({**FOG_BOX, "shape": [MIRROR, {
        "type": "quad", "center": [0.0, 0.0, 3.5], "normal": [0.0, 0.0, -1.0],
        "size": [6.0, 6.0], "material": {"type": "diffuse", "albedo": [0.7, 0.6, 0.5]}}]},
        **{"medium.0.sigma_s": [0.0, 0.0, 0.0], "medium.0.sigma_a": [sigma_a] * 3,
           "camera.position": [0.0, 0.0, 3.0], "light.0.position": [0.3, 0.2, 1.0]})
    if medium_type == "grid":
        np.save(folder / "ones.npy", np.ones((5, 6, 7), np.float32))
        data["medium"][0].update(type="grid", file="ones.npy")
    from beamviz.scene.load import scene_from_dict

    return prepare(scene_from_dict(data, base_dir=folder))


def test_camera_paths_through_a_grid_medium_see_what_the_homogeneous_one_does(tmp_path):
    """A grid of constant density 1 is the homogeneous medium of the same coefficients: the
    wall seen in the mirror through absorbing smoke (the transmittance of both legs of the
    camera path and of the light's shadow rays, ray-marched through the grid) must come out
    as in the homogeneous medium, where it is exact."""
    empty = BeamBatch.empty()
    images = {kind: CpuBackend(p := _absorbing_mirror_room(tmp_path, kind, 0.3)).render_pass(
        empty, 0.05, (0.0, 0.0), pass_index=2) for kind in ("homogeneous", "grid")}
    assert plan_for(p).camera_paths.on and p.media.heterogeneous.any()
    seen = images["homogeneous"].sum(axis=2) > 0
    assert seen.sum() > 30  # the wall in the mirror
    np.testing.assert_allclose(images["grid"], images["homogeneous"], rtol=1e-6, atol=0)
    clear = CpuBackend(_absorbing_mirror_room(tmp_path, "homogeneous", 0.0)).render_pass(
        empty, 0.05, (0.0, 0.0), pass_index=2)
    assert np.all(clear[seen] > 1.5 * images["homogeneous"][seen])  # the smoke does absorb
