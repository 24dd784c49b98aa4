"""The beam billboards cover every pixel whose ray the Beam×Beam 1D estimate counts.

The billboard is only a coverage proxy (passes/beams.glsl, docs/theory.md 4.3): a pixel it
misses loses the whole contribution of that beam. For each beam, drawn alone with the pass's
own quads and a constant fragment (FILL_ONLY), every pixel whose centre ray passes the
estimator's tests in float64 (u < r, t_b > 0, 0 < v_b < ℓ, not near-parallel) must have a
fragment. Beams from a shot pass and made ones: sub-pixel radii, beams almost end-on, one
passing just outside the eye's kernel reach, one reaching behind the eye.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from beamviz.beams import BeamBatch
from beamviz.gpu.layouts import pack_beams
from beamviz.gpu.passes.beams import BeamSplatPass
from beamviz.numerics import PARALLEL_EPS
from beamviz.render_gpu import GpuBackend
from beamviz.scene.load import load_scene
from beamviz.scene.prepare import prepare
from beamviz.shoot.shooter import shoot_pass

WIDTH, HEIGHT = 96, 64
MARGIN = 1e-4  # pixels this close (relatively) to a test's boundary are not judged


def _counted(camera, beams: BeamBatch, radius: float) -> np.ndarray:
    """(B, H, W): the pixels whose centre ray the estimator counts for each beam, leaving
    out those within MARGIN of a boundary (float32 may decide them either way)."""
    y, x = np.mgrid[0:HEIGHT, 0:WIDTH]
    w = camera.directions_at(x.ravel() + 0.5, y.ravel() + 0.5)
    eye = np.asarray(camera.position, float)
    masks = np.zeros((len(beams), HEIGHT * WIDTH), bool)
    data = beams.data
    for i, (origin, b, length) in enumerate(zip(data["origin"], data["direction"], data["length"],
                                                strict=True)):
        start = origin - eye
        m = np.cross(b, start)
        n = np.cross(w, b)
        sin2 = np.einsum("pk,pk->p", n, n)
        c = w @ m
        t_b = -(n @ m) / sin2
        v_b = t_b * (w @ b) - start @ b
        inside = ((c * c < (1 - MARGIN) * radius**2 * sin2) & (t_b > MARGIN * length)
                  & (v_b > MARGIN * length) & (v_b < (1 - MARGIN) * length)
                  & (sin2 > (1 + MARGIN) * PARALLEL_EPS))
        masks[i] = inside
    return masks.reshape(-1, HEIGHT, WIDTH)


def _made_beams(camera) -> BeamBatch:
    """Hard cases for the billboard geometry, placed in front of the camera."""
    eye = np.asarray(camera.position, float)
    forward, right, up = (np.asarray(v, float) for v in (camera.forward, camera.right,
                                                         camera.up))
    starts, dirs, lengths = [], [], []

    def beam(start, direction, length):
        starts.append(start)
        dirs.append(direction / np.linalg.norm(direction))
        lengths.append(length)

    beam(eye + 2.0 * forward - 0.6 * right, right + 0.1 * up, 1.2)      # across the view
    beam(eye + 1.5 * forward, forward + 0.01 * right, 2.0)              # almost end-on
    beam(eye + 0.8 * forward + 0.3 * up, -forward + 0.2 * up, 1.5)      # towards the eye
    beam(eye - 0.5 * forward + 0.025 * right, forward + 0.05 * up, 3.0)  # from behind it
    beam(eye + 3.0 * forward - up, up + 0.3 * right, 2.0)               # far, steep
    n = len(starts)
    return BeamBatch.build(np.array(starts), np.array(dirs), np.array(lengths),
                           np.ones((n, 3)), np.zeros(n, int), np.zeros(n, int), np.arange(n))


@pytest.mark.parametrize(("radius", "judged"), [(0.02, 2000), (0.002, 300)])
def test_billboards_cover_every_counted_pixel(gpu_ctx, radius, judged):
    scene = load_scene("scenes/spotlight_fog.toml")
    prepared = prepare(replace(scene, film=replace(scene.film, width=WIDTH, height=HEIGHT)))
    camera = prepared.camera
    shot = shoot_pass(prepared, 1, 300).beams
    pick = np.random.default_rng(0).choice(len(shot), 120, replace=False)
    beams = BeamBatch.concatenate([BeamBatch.from_records(shot.data[pick]),
                                   _made_beams(camera)])
    expected = _counted(camera, beams, radius)
    backend = GpuBackend(prepared, gpu_ctx)
    fill = BeamSplatPass(backend.ctx, backend.shaders, kernel=prepared.settings.kernel,
                         fill_only=True)
    missed = []
    try:
        backend.render_pass(BeamBatch.empty(), radius, (0.0, 0.0))  # the camera textures
        for i in range(len(beams)):
            fill.upload(pack_beams(BeamBatch.from_records(beams.data[i:i + 1]),
                                   camera.position, prepared.media))
            backend.target.clear()
            fill.execute(backend.target, backend.camera_textures.surface_distance,
                         backend.camera_textures, camera, radius, (0.0, 0.0), backend.near,
                         backend.far)
            covered = backend.target.read()[..., 0] > 0
            missed.append(int(np.count_nonzero(expected[i] & ~covered)))
    finally:
        fill.release()
        backend.close()
    assert expected.sum() > judged, "the beams cover too few pixels to judge"
    assert sum(missed) == 0, f"pixels missed per beam: {[m for m in missed if m]}"
