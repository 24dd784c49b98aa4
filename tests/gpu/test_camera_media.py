"""The camera rays' medium boundaries found on the GPU (gpu/passes/camera_media.py) against
the CPU walk of the same pixel rays through the ray engine (beamviz.tracing.walk).

Both give each pixel ray's optical depth as a piecewise-linear function of t; it is compared
at many t per pixel (the layers may differ in form: coincident faces of touching boxes are
two zero-length steps on the GPU, one on the CPU), as are the scattering flags the
point-data estimate reads. A pixel ray that grazes an edge may be decided differently by the
rasterizer and the ray engine, so a few pixels per image may differ.
"""

from __future__ import annotations

import copy
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from beamviz.camera_trace import trace_camera
from beamviz.gpu.medium_regions import medium_regions, single_interval_sigma_t
from beamviz.gpu.passes.camera_media import CameraMediaPass
from beamviz.gpu.passes.surfaces import SurfacePass
from beamviz.gpu.shaders import ShaderLibrary
from beamviz.gpu.targets import CameraTextures, camera_interval, to_gl_rows
from beamviz.render import pass_camera, shoot_for_pass
from beamviz.render_gpu import GpuBackend
from beamviz.scene.load import load_scene, scene_from_dict
from beamviz.scene.prepare import prepare
from beamviz.tracing import FAR
from tests.scenes import FOG_BOX, with_changes
from tests.unit.test_medium_boundaries import SCENE as TOUCHING_BOXES

ROOT = Path(__file__).resolve().parents[2]
# Where τ and the flags are compared, as fractions of each ray's length to its surface (or,
# past its last boundary, 1.5 times that boundary); at the surface itself no flag is read.
FRACTIONS = np.linspace(0.0, 1.0, 41)[1:-1]
TOLERANCE = 1e-5  # relative to the ray's largest τ: float32 rounding of t and of the sums
MAX_DIFFERENT = 0.01  # fraction of pixels allowed to differ (edge pixels)


def _touching_boxes():
    data = copy.deepcopy(TOUCHING_BOXES)
    data["medium"][1]["sigma_s"] = [0.0, 0.0, 0.0]  # the haze only absorbs: flags differ
    return scene_from_dict(with_changes(data, **{"film.width": 48, "film.height": 32}))


def _bundled(name, **camera):
    scene = load_scene(ROOT / "scenes" / f"{name}.toml")
    return replace(scene, film=replace(scene.film, width=48, height=32),
                   camera=replace(scene.camera, **camera))


CASES = {
    "touching boxes": _touching_boxes,
    "fog filling a sphere": lambda: _bundled("spotlight_fog"),
    "camera inside a medium": lambda: scene_from_dict(with_changes(
        FOG_BOX, **{"film.width": 48, "film.height": 32})),
    "camera inside the sphere of fog": lambda: _bundled("spotlight_fog",
                                                        position=(0.2, 1.0, 0.3)),
    "thin lens": lambda: _bundled("spotlight_fog", lens_radius=0.15, focus_distance=4.0),
}


def _gpu_camera(ctx, prepared, camera, jitter, *, interval=False):
    """The GPU's layers (P, L, 4), flags (P, L) and surface distances (P,) of the pixel rays,
    and with `interval` their CAMERA_INTERVAL texels (P, 4) (else None)."""
    shaders = ShaderLibrary()
    surfaces = SurfacePass(ctx, shaders, prepared)
    media = CameraMediaPass(ctx, shaders, prepared, interval=interval)
    textures = CameraTextures(ctx, camera.width, camera.height)
    try:
        extent = max(prepared.extent, 1e-6)
        near, far = 1e-4 * extent, 1e4 * extent
        surfaces.draw_visibility(camera, jitter, near, far)
        media.execute(camera, jitter, surfaces.distance, textures, near, far)
        w, h, n = textures.depth_layers.size
        depth = np.frombuffer(textures.depth_layers.read(), np.float32).reshape(n, h, w, 4)
        flags = np.frombuffer(textures.scatter_layers.read(), np.float32).reshape(n, h, w)
        depth = np.stack([to_gl_rows(x) for x in depth], axis=2).reshape(h * w, n, 4)
        flags = np.stack([to_gl_rows(x) for x in flags], axis=2).reshape(h * w, n)
        texel = None
        if interval:
            texel = np.frombuffer(textures.interval.read(), np.float32)
            texel = to_gl_rows(texel.reshape(h, w, 4)).reshape(-1, 4)
        return depth, flags, surfaces.read_distance().reshape(-1), texel
    finally:
        for resource in (textures, media, surfaces):
            resource.release()


def _layer_depth(layers, t):
    """camera_depth.glsl's camera_optical_depth for every pixel (P,) at t (P,)."""
    out = layers[:, -1, 1:].copy()
    done = np.zeros(len(t), bool)
    for k in range(1, layers.shape[1]):
        prev, nxt = layers[:, k - 1], layers[:, k]
        here = ~done & (t <= nxt[:, 0])
        span = nxt[:, 0] - prev[:, 0]
        f = np.where(span > 0, (t - prev[:, 0]) / np.where(span > 0, span, 1.0), 0.0)
        out[here] = (prev[:, 1:] + f[:, None] * (nxt[:, 1:] - prev[:, 1:]))[here]
        done |= here
    return out


def _layer_flags(layers, flags, t):
    """camera_depth.glsl's camera_scatters."""
    out = np.zeros(len(t), bool)
    done = np.zeros(len(t), bool)
    for k in range(1, layers.shape[1]):
        here = ~done & (t < layers[:, k, 0])
        out[here] = flags[here, k - 1] > 0.5
        done |= here
    return out


@pytest.mark.parametrize("case", list(CASES))
def test_gpu_camera_media_match_the_cpu_walk(gpu_ctx, case):
    prepared = prepare(CASES[case]())
    camera = pass_camera(prepared, 3)  # the lens case: a lens point off the axis
    jitter = (0.21, -0.34)
    depth, flags, distance, _ = _gpu_camera(gpu_ctx, prepared, camera, jitter)
    walk = trace_camera(prepared, jitter, shade_surfaces=False, camera=camera,
                        march_grids=False).walk
    end = np.minimum(walk.end_t, distance.astype(float))
    finite = np.isfinite(end) & (end < 1e29)
    last = np.max(np.where(walk.boundary_t < 1e29, walk.boundary_t, 0.0), axis=1)
    end = np.where(finite, end, 1.5 * last + 1.0)
    media, sigma = prepared.media, prepared.media.sigma_t_uniform
    table = np.concatenate([media.scatters, [False]])
    bad = np.zeros(len(end), bool)
    scale = np.maximum(walk.optical_depth(sigma, end).max(axis=1), 1e-6)
    for fraction in FRACTIONS:
        t = fraction * end
        expected = walk.optical_depth(sigma, t)
        got = _layer_depth(depth.astype(float), t)
        bad |= np.abs(got - expected).max(axis=1) > TOLERANCE * scale
        k = np.clip(np.sum(walk.boundary_t[:, 1:] <= t[:, None], axis=1), 0,
                    walk.medium.shape[1] - 1)
        cpu_flags = table[walk.medium[np.arange(len(t)), k]] & (t < walk.end_t)
        bad |= _layer_flags(depth, flags, t.astype(np.float32)) != cpu_flags
    crossing = np.count_nonzero(np.diff(walk.boundary_t, axis=1) > 0, axis=1) > 1
    assert crossing.sum() >= 0.2 * len(end), "the case crosses too few boundaries"
    assert bad.mean() <= MAX_DIFFERENT, f"{bad.sum()} of {len(bad)} pixels differ"


def _fog_sphere():
    """Fog bounded by an invisible sphere (a polytope region), seen from outside."""
    data = with_changes(FOG_BOX, **{"film.width": 48, "film.height": 32,
                                    "medium.0.box": ...})
    data["shape"] = [{"type": "sphere", "center": [0.0, 0.0, 0.0], "radius": 1.2,
                      "interior": "fog", "material": {"type": "null"}}]
    return scene_from_dict(data)


INTERVAL_CASES = {**{name: CASES[name] for name in CASES if name != "touching boxes"},
                  "fog bounded by a sphere": _fog_sphere}


def test_one_interval_needs_one_convex_region_in_vacuum():
    assert single_interval_sigma_t(medium_regions(prepare(_touching_boxes()))[0]) is None
    sphere = single_interval_sigma_t(medium_regions(prepare(_fog_sphere()))[0])
    np.testing.assert_allclose(sphere, [0.5, 0.5, 0.5])
    # The ocean's water box is a dielectric the camera is outside of: only the air's haze.
    ocean = prepare(load_scene(ROOT / "scenes" / "ocean.toml"))
    np.testing.assert_array_equal(single_interval_sigma_t(medium_regions(ocean)[0]),
                                  ocean.media.sigma_t[ocean.media.names.index("haze")])
    clear = with_changes(FOG_BOX, **{"medium": ...})
    assert not single_interval_sigma_t(medium_regions(prepare(scene_from_dict(clear)))[0]).any()


@pytest.mark.parametrize("case", list(INTERVAL_CASES))
def test_gpu_camera_interval_gives_the_cpu_walks_optical_depth(gpu_ctx, case):
    """The one texel the beam pass reads with CAMERA_INTERVAL, (s, t_in, t_out), gives each
    pixel ray's optical depth σt (clamp(t, t_in, t_out) - t_in) as the CPU walk does, and
    the CPU's own texel (`camera_interval`, uploaded where the CPU walks the rays) agrees."""
    prepared = prepare(INTERVAL_CASES[case]())
    sigma = single_interval_sigma_t(medium_regions(prepared)[0])
    assert sigma is not None and sigma.any()
    camera = pass_camera(prepared, 3)
    jitter = (0.21, -0.34)
    texel = _gpu_camera(gpu_ctx, prepared, camera, jitter, interval=True)[3].astype(float)
    walk = trace_camera(prepared, jitter, shade_surfaces=False, camera=camera,
                        march_grids=False).walk
    cpu_texel = camera_interval(walk, prepared.media.sigma_t_uniform,
                                np.minimum(walk.end_t, FAR))
    end = np.minimum(np.minimum(walk.end_t, texel[:, 0]), 1e3)
    scale = np.maximum(walk.optical_depth(prepared.media.sigma_t_uniform, end).max(axis=1),
                       1e-6)
    bad = np.zeros(len(end), bool)
    for fraction in FRACTIONS:
        t = fraction * end
        expected = walk.optical_depth(prepared.media.sigma_t_uniform, t)
        for got in (texel, cpu_texel):
            tau = sigma * (np.clip(t, got[:, 1], got[:, 2]) - got[:, 1])[:, None]
            bad |= np.abs(tau - expected).max(axis=1) > TOLERANCE * scale
    assert np.mean(cpu_texel[:, 2] > cpu_texel[:, 1]) >= 0.2, "too few rays meet the medium"
    assert bad.mean() <= MAX_DIFFERENT, f"{bad.sum()} of {len(bad)} pixels differ"


@pytest.mark.parametrize("case", ["fog filling a sphere", "touching boxes"])
def test_a_pass_from_the_cpu_walk_renders_what_the_gpu_media_render(gpu_ctx, case):
    """The beam pass reads the interval texel (or, for touching boxes, the layers) the same
    whether the CPU walk uploaded it or the GPU found it."""
    prepared = prepare(CASES[case]())
    shot = shoot_for_pass(prepared, 2, needs_points=False)
    images = []
    for gpu_camera in (True, False):
        backend = GpuBackend(prepared, gpu_ctx, gpu_camera=gpu_camera)
        try:
            assert backend.reads_camera_interval == (case != "touching boxes")
            images.append(backend.render_pass(shot.beams, 0.05, (0.21, -0.34), pass_index=2))
        finally:
            backend.close()
    gpu, cpu = images
    assert gpu.max() > 0
    differs = np.abs(gpu - cpu).max(axis=2) > 1e-4 * gpu.max()
    assert differs.mean() <= MAX_DIFFERENT, f"{differs.sum()} pixels differ"
