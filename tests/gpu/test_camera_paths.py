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


def test_the_benchmarks_compute_pass_evaluates_the_cpu_estimate(gpu_ctx):
    """`bench --camera-paths` times a brute-force compute pass as the other way to give the
    GPU its secondary segments; where its simplifications hold (one convex grey medium that
    holds every segment's start, fixed widths) it must give the CPU's Beam×Beam 1D of the
    same segments, or the time it reports would be the time of something else."""
    from beamviz.bench import segment_pairs
    from beamviz.camera_paths import joined, trace_paths
    from beamviz.camera_trace import trace_camera
    from beamviz.estimators import bb1d
    from beamviz.gpu.shaders import ShaderLibrary

    prepared = prepare(mirror_scene(**{"medium.0.sigma_s": [0.12, 0.12, 0.12],
                                       "render.beams_per_pass": 3000}))
    frame = trace_camera(prepared, (0.0, 0.0), shade_surfaces=False)
    segments = joined(trace_paths(prepared, prepared.camera.position, frame.directions,
                                  frame.walk, None, np.random.default_rng(1)))
    beams = shoot_for_pass(prepared, 1, needs_points=False).beams
    radius = 0.05
    cpu = bb1d.medium_radiance(segments.origins, segments.directions, segments.walk, beams,
                               prepared.media, radius, "box", None, parallel_radius=None)
    _, gpu = segment_pairs(gpu_ctx, ShaderLibrary(), segments, beams, prepared, radius)
    assert_matches(gpu.astype(float)[:, None, :], cpu[:, None, :], min_lit=100)
