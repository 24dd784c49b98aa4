"""Hard cases stay finite and accurate on both backends (docs/theory.md §6, docs/numerics.md).

Every case renders with all pixels finite and non-negative on the CPU reference and the GPU;
where the float64 reference is the exact answer, the float32 GPU image is within the same
relative-RMSE bound as the GPU = CPU tests (1e-3): float32 rounding of closest points and
kernel-edge decisions flips at most a few contributions per image.
"""

from __future__ import annotations

import copy
from dataclasses import replace

import numpy as np
import pytest

from beamviz.beams import BeamBatch
from beamviz.render_cpu import CpuBackend
from beamviz.render_gpu import GpuBackend
from beamviz.scene.load import scene_from_dict
from beamviz.scene.prepare import prepare
from beamviz.shoot.shooter import shoot_pass
from tests.gpu.matching import assert_matches
from tests.scenes import FOG_BOX

TOLERANCE = 1e-3


def _scene(**render):
    data = copy.deepcopy(FOG_BOX)
    data["render"].update(render)
    scene = scene_from_dict(data)
    return replace(scene, film=replace(scene.film, width=48, height=32))


def _both(ctx, prepared, beams, radius, jitter=(0.17, 0.29)):
    cpu = CpuBackend(prepared).render_pass(beams, radius, jitter)
    backend = GpuBackend(prepared, ctx)
    try:
        gpu = backend.render_pass(beams, radius, jitter)
    finally:
        backend.close()
    for img in (cpu, gpu):
        assert np.all(np.isfinite(img)) and np.all(img >= 0)
    return cpu, gpu


def _rel(a, b):
    return float(np.sqrt(np.mean((a - b) ** 2)) / max(np.sqrt(np.mean(b**2)), 1e-300))


def _beams(origins, dirs, lengths, medium=0):
    d = np.asarray(dirs, float)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    n = len(d)
    return BeamBatch.build(np.asarray(origins, float), d, np.asarray(lengths, float),
                           np.ones((n, 3)), np.full(n, medium), np.zeros(n, int), np.arange(n))


@pytest.mark.parametrize("g", [0.999, -0.999, 1e-6])
def test_beams_parallel_and_into_the_eye(gpu_ctx, g):
    data = copy.deepcopy(FOG_BOX)
    data["medium"][0]["g"] = g
    prepared = prepare(replace(scene_from_dict(data),
                               film=scene_from_dict(data).film.__class__(48, 32)))
    eye = prepared.camera.position
    # Collimated beams along the view axis (towards and away from the eye), and beams a hair
    # off parallel: phase peak and 1/sinθ at once.
    tilt = np.radians([0.0, 0.05, 0.2, 1.0])
    dirs = [[np.sin(a), 0.0, np.cos(a)] for a in tilt] + [[np.sin(a), 0.0, -np.cos(a)]
                                                           for a in tilt]
    origins = ([eye + np.array([0.01 * k, 0.02, -3.0]) for k in range(4)]
               + [eye + np.array([0.01 * k, -0.02, -0.5]) for k in range(4)])
    beams = _beams(origins, dirs, np.full(8, 2.5))
    cpu, gpu = _both(gpu_ctx, prepared, beams, 0.02)
    assert_matches(gpu, cpu, min_lit=20)  # the eight beams light 25 pixels at every g


def test_vacuum_like_medium_is_linear_in_sigma_s(gpu_ctx):
    images = []
    for sigma_s in (1e-8, 2e-8):
        data = copy.deepcopy(FOG_BOX)
        data["medium"][0].update(sigma_a=[0.0] * 3, sigma_s=[sigma_s] * 3)
        data["render"]["beams_per_pass"] = 500
        prepared = prepare(scene_from_dict(data))
        beams = shoot_pass(prepared, 1).beams
        images.append(_both(gpu_ctx, prepared, beams, 0.05))
    (cpu1, gpu1), (cpu2, gpu2) = images
    assert cpu1.max() > 0
    # σs enters once (no σs/σt ratio, no cancelling exponentials): exactly linear up to the
    # transmittance e^{-σt L} ≈ 1 - 1e-7.
    np.testing.assert_allclose(cpu2, 2 * cpu1, rtol=1e-6)
    assert _rel(gpu2, 2 * gpu1) < 1e-5 and _rel(gpu1, cpu1) < TOLERANCE


def test_very_thick_medium(gpu_ctx):
    data = copy.deepcopy(FOG_BOX)
    data["medium"][0].update(sigma_a=[50.0, 100.0, 150.0], sigma_s=[60.0, 20.0, 1.0])
    data["render"].update(max_bounces=50, beams_per_pass=500)
    prepared = prepare(scene_from_dict(data))
    shot = shoot_pass(prepared, 1)
    np.testing.assert_allclose(shot.ledger.accounted(), shot.ledger.emitted, rtol=1e-10)
    assert shot.beams.dropped_nonfinite == 0
    long_beam = _beams([[-3.5, 0.3, 0.0]], [[1.0, 0.0, 0.0]], [7.0])  # σt·ℓ ≈ 770 to 1050
    cpu, gpu = _both(gpu_ctx, prepared, BeamBatch.concatenate([shot.beams, long_beam]), 0.05)
    # Seen from 3 m through σt ≥ 51/m, the float64 answer is below 1e-140: float32 holds
    # nothing of it, and must give exactly zero rather than NaN or noise.
    assert cpu.max() < 1e-140
    assert np.all(gpu == 0.0)
    # A beam 5 cm in front of the eye: visible where it crosses the view, while its far part
    # lies ~1000 optical depths away.
    eye = prepared.camera.position
    near_beam = _beams([eye + np.array([-0.1, 0.0, -0.05])], [[1.0, 0.0, 0.0]], [7.0])
    cpu, gpu = _both(gpu_ctx, prepared, near_beam, 0.01)
    assert cpu.max() > 1e-6
    assert _rel(gpu, cpu) < TOLERANCE


# A 14 µm beam is seen only by the pixel rays that pass within it (3 of 1536 pixels with
# these beams); a 30 m one covers the whole film.
@pytest.mark.parametrize(("radius", "min_lit"), [(1e-6 * 8 * np.sqrt(3), 3), (30.0, 48 * 32)])
def test_tiny_and_huge_radii(gpu_ctx, radius, min_lit):
    prepared = prepare(_scene(beams_per_pass=300, max_bounces=2))
    beams = shoot_pass(prepared, 1).beams
    cpu, gpu = _both(gpu_ctx, prepared, beams, radius)
    assert_matches(gpu, cpu, min_lit=min_lit)


def test_zero_and_sub_epsilon_length_beams(gpu_ctx):
    prepared = prepare(_scene())
    eye = prepared.camera.position
    beams = _beams([eye + np.array([0.0, 0.0, -2.0])] * 3, [[1.0, 0, 0]] * 3,
                   [0.0, 1e-300, 1e-12])
    assert len(beams) == 2 and beams.dropped_empty == 1
    _, gpu = _both(gpu_ctx, prepared, beams, 0.05)
    assert gpu.max() < 1e-6  # a 1e-12 m beam carries a 1e-12 share of a beam's light


def test_far_from_the_origin(gpu_ctx):
    offset = np.array([1e4, -1e4, 1e4])
    near = copy.deepcopy(FOG_BOX)
    far = copy.deepcopy(FOG_BOX)
    far["camera"]["position"] = list(np.add(far["camera"]["position"], offset))
    far["camera"]["look_at"] = list(np.add(far["camera"]["look_at"], offset))
    far["light"][0]["position"] = list(np.add(far["light"][0]["position"], offset))
    box = far["medium"][0]["box"]
    box["min"], box["max"] = list(np.add(box["min"], offset)), list(np.add(box["max"], offset))
    images = []
    for data in (near, far):
        data["render"].update(beams_per_pass=800, max_bounces=0)
        prepared = prepare(scene_from_dict(data))
        images.append(_both(gpu_ctx, prepared, shoot_pass(prepared, 1).beams, 0.05))
    (cpu_near, _), (cpu_far, gpu_far) = images
    assert cpu_near.max() > 0
    # Same photons (positions differ by the offset, float64) and eye-relative GPU data.
    assert _rel(cpu_far, cpu_near) < 1e-6
    assert _rel(gpu_far, cpu_near) < TOLERANCE
