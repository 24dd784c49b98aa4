"""GPU = CPU for surface photons, and the caustic of a spot light through a mirror.

The splat pass (gpu/passes/surface_photons.py) must reproduce the float64 gather
(estimators/surface_photons.py) for the same photons, radius, kernel and jitter: each case
renders one pass with and without the photons on both backends and compares the photons'
light at a relative RMSE below 1e-3 (float32 positions and distances against float64; only
pixels whose surface point lies within rounding of a box kernel's edge can differ by a whole
contribution). Then the caustic room (tests/surface_photon_scenes.py) rendered progressively
on both backends: the images agree, and the GPU's caustic matches the mirrored spot light.
"""

from __future__ import annotations

import copy

import numpy as np
import pytest

from beamviz.accuracy.metrics import rel_rmse
from beamviz.beams import BeamBatch
from beamviz.camera_trace import trace_camera
from beamviz.render import Renderer
from beamviz.render_cpu import CpuBackend
from beamviz.render_gpu import GpuBackend
from beamviz.scene.load import scene_from_dict
from beamviz.scene.prepare import prepare
from beamviz.shoot.shooter import shoot_pass
from tests.gpu.matching import TOLERANCE, assert_matches
from tests.surface_photon_scenes import CAUSTIC_BOX, caustic_box, caustic_radiance

JITTER = (0.23, -0.31)


def _room(*, kernel="box", fog=False, camera=None):
    """The caustic room with a mirror sphere and a spot at a slant (photons on the floor and
    on the walls, after diffuse, mirror and (with fog) medium events)."""
    data = copy.deepcopy(CAUSTIC_BOX)
    data["film"] = {"width": 64, "height": 48}
    data["render"].update(max_bounces=3, kernel=kernel)
    data["light"][0].update(direction=[0.4, -1.0, 0.2], cone_angle=35)
    data["shape"].append({"type": "sphere", "center": [0.3, 0.35, -0.3], "radius": 0.3,
                          "material": {"type": "mirror"}})
    if camera is not None:
        data["camera"].update(camera)
    if fog:
        data["medium"] = [{"name": "fog", "type": "homogeneous",
                           "sigma_a": [0.1, 0.2, 0.3], "sigma_s": [0.4, 0.3, 0.2],
                           "box": {"min": [-0.95, 0.01, -0.95], "max": [0.95, 1.2, 0.95]}}]
    return prepare(scene_from_dict(data))


def _compare(ctx, prepared, radius: float, *, min_lit: int = 200):
    photons = shoot_pass(prepared, 2, 4000, store_surface_photons=True).surface_photons
    assert len(photons) > 500
    empty = BeamBatch.empty()
    cpu = CpuBackend(prepared)
    gpu = GpuBackend(prepared, ctx)
    try:
        ref = (cpu.render_pass(empty, 0.01, JITTER, surface_photons=photons,
                               surface_radius=radius)
               - cpu.render_pass(empty, 0.01, JITTER))
        got = (gpu.render_pass(empty, 0.01, JITTER, surface_photons=photons,
                               surface_radius=radius)
               - gpu.render_pass(empty, 0.01, JITTER))
    finally:
        gpu.close()
    return assert_matches(got, ref, min_lit=min_lit, nonnegative=False)


@pytest.mark.parametrize("kernel", ["box", "epanechnikov"])
def test_floor_and_walls(gpu_ctx, kernel):
    """Looking into the corner of floor and back wall: the normal test separates them."""
    prepared = _room(kernel=kernel, camera={"position": [0.0, 1.2, 0.9],
                                            "look_at": [0.0, 0.3, -1.0]})
    _compare(gpu_ctx, prepared, 0.06)


def test_medium_on_the_camera_leg(gpu_ctx):
    prepared = _room(kernel="epanechnikov", fog=True)
    assert prepared.camera_medium == -1  # the eye is above the fog: every ray enters it
    _compare(gpu_ctx, prepared, 0.05)


def test_small_radius_and_eye_near_a_photon(gpu_ctx):
    """A radius of a few pixels (the guard band matters), and the camera almost on the floor
    (photons within 1.01 r of the eye take the full-screen fallback)."""
    _compare(gpu_ctx, _room(), 0.012, min_lit=50)
    low = _room(camera={"position": [0.0, 0.02, 0.9], "look_at": [0.0, 0.0, -1.0]})
    _compare(gpu_ctx, low, 0.05, min_lit=50)


def test_caustic_gpu_matches_cpu_and_the_virtual_spot_light(gpu_ctx):
    """The caustic room, 4 passes of 20 000 paths, rendered by both backends.

    The backends see the same photons (the shooter is shared), so their images differ only
    by float32 rounding: relative RMSE < 1e-3. The GPU's block mean over the caustic's
    interior must match the analytic value within the tolerance derived for the CPU in
    tests/unit/test_surface_photons.py (5/√M + r_1²/12, M the photons landing in the
    interior's footprint).
    """
    prepared = prepare(caustic_box())
    images = {}
    for name, backend in (("cpu", CpuBackend(prepared)), ("gpu", GpuBackend(prepared, gpu_ctx))):
        renderer = Renderer(prepared, backend)
        try:
            renderer.run(prepared.settings.passes)
        finally:
            renderer.close()
        images[name] = renderer.image
        assert renderer.counters.values["Surface photons/stored"] == 4 * 20000
    err = rel_rmse(images["gpu"], images["cpu"])
    assert err < TOLERANCE, f"GPU vs CPU relative RMSE {err:.2e}"
    frame = trace_camera(prepared, (0.0, 0.0), shade_surfaces=False)
    points = prepared.camera.position + frame.directions * frame.walk.end_t[:, None]
    expected, interior = caustic_radiance(points, inner_angle=9.0)
    m_photons = 0
    for i in range(1, prepared.settings.passes + 1):
        pos = shoot_pass(prepared, i, store_surface_photons=True).surface_photons["position"]
        d = pos - np.array([0.0, 3.0, 0.0])
        m_photons += int(np.sum(-d[:, 1] / np.linalg.norm(d, axis=1) >= np.cos(np.radians(9))))
    tolerance = 5.0 / np.sqrt(m_photons) + prepared.surface_radius**2 / 12.0
    got = images["gpu"].reshape(-1, 3)
    ratio = got[interior].mean(axis=0) / expected[interior].mean()
    assert np.all(np.abs(ratio - 1.0) < tolerance), (ratio, tolerance)
