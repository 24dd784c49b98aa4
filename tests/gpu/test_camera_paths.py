"""GPU = CPU for what the camera sees through mirrors and dielectrics: the GPU backend keeps
its rasterized primary segments and adds the CPU-traced camera paths (the hybrid), so with
the same photon data a pass matches the CPU reference, the specular part included."""

from __future__ import annotations

import numpy as np

from beamviz.render import shoot_for_pass
from beamviz.render_cpu import CpuBackend
from beamviz.render_gpu import GpuBackend
from beamviz.scene.prepare import prepare
from tests.gpu.matching import assert_matches
from tests.scenes import build
from tests.unit.test_camera_paths import BALL_SCENE, mirror_scene


def _both(prepared, pass_index: int = 2):
    shot = shoot_for_pass(prepared, pass_index, needs_points=False)
    args = (shot.beams, 0.05, (0.1, -0.2))
    kwargs = dict(pass_index=pass_index, surface_photons=shot.surface_photons,
                  surface_radius=0.1)
    cpu = CpuBackend(prepared).render_pass(*args, **kwargs)
    return cpu, shot, args, kwargs


def _gpu(prepared, gpu_ctx, args, kwargs):
    backend = GpuBackend(prepared, gpu_ctx)
    try:
        return backend.render_pass(*args, **kwargs), dict(backend.stage_seconds)
    finally:
        backend.close()


def test_gpu_mirror_pass_matches_the_cpu(gpu_ctx):
    prepared = prepare(mirror_scene(**{"render.beams_per_pass": 3000}))
    cpu, _, args, kwargs = _both(prepared)
    gpu, stages = _gpu(prepared, gpu_ctx, args, kwargs)
    assert stages["camera paths"] > 0
    assert_matches(gpu, cpu, min_lit=250)
    # The reflected legs matter: without them the mirror pixels are far darker.
    flat = prepare(mirror_scene(**{"render.beams_per_pass": 3000, "render.camera_depth": 0}))
    assert _gpu(flat, gpu_ctx, args, kwargs)[0].sum() < 0.7 * gpu.sum()


def test_gpu_glass_ball_pass_matches_the_cpu(gpu_ctx):
    """A glass ball (ior 1.5, fog inside) before a lit wall, surface photons on: refraction,
    Fresnel choices from the pass stream and the wall shaded at the end of the paths."""
    prepared = prepare(build(BALL_SCENE, **{"shape.0.material.ior": 1.5,
                                            "render.max_bounces": 2}))
    cpu, _, args, kwargs = _both(prepared)
    gpu, _ = _gpu(prepared, gpu_ctx, args, kwargs)
    assert_matches(gpu, cpu, min_lit=250)
    assert np.all(np.isfinite(gpu))


def test_gpu_glass_ball_through_a_thin_lens_matches_the_cpu(gpu_ctx):
    """Depth of field and camera paths together: the pass's lens sample moves the eye of the
    rasterized primary segments and of the CPU-traced paths alike."""
    from beamviz.render import pass_camera

    prepared = prepare(build(BALL_SCENE, **{"shape.0.material.ior": 1.5,
                                            "camera.lens_radius": 0.08,
                                            "camera.focus_distance": 3.0}))
    cam = pass_camera(prepared, 2)
    assert np.linalg.norm(cam.lens_offset) > 0.01  # a lens point away from the centre
    cpu, _, args, kwargs = _both(prepared)
    kwargs = {**kwargs, "camera": cam}
    cpu = CpuBackend(prepared).render_pass(*args, **kwargs)
    gpu, _ = _gpu(prepared, gpu_ctx, args, kwargs)
    assert_matches(gpu, cpu, min_lit=250)
    pinhole = CpuBackend(prepared).render_pass(*args, **{**kwargs, "camera": prepared.camera})
    assert np.abs(pinhole - cpu).max() > 0.05 * cpu.max()  # the lens changes the view
