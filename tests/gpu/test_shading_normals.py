"""The surface pass shades with interpolated vertex normals (passes/surface_shade.glsl
shading_normal): a tessellated sphere, analytic or a mesh file without normals, matches the
exact sphere's closed form (tests/smooth_sphere.py), as the CPU does."""

from __future__ import annotations

import moderngl
import numpy as np
import pytest

from beamviz.camera_trace import trace_camera
from beamviz.gpu.passes.surfaces import SurfacePass
from beamviz.gpu.shaders import ShaderLibrary
from beamviz.gpu.targets import CameraTextures
from beamviz.scene.prepare import prepare
from tests import smooth_sphere

JITTER = (0.0, 0.0)
# In units of the cosine (of ρE/π): the CPU's errors (tests/unit/test_shading_normals.py)
# plus the float32 barycentric weights from eye-relative corners. Measured: 2.2e-5 at most
# (sphere; below 1e-6 at most pixels) and 9e-4 (trimesh's normals); flat facets, 0.03.
TOLERANCE = {"sphere": 1e-4, "mesh": 2e-3}


@pytest.mark.parametrize("shape", ["sphere", "mesh"])
def test_tessellated_sphere_is_shaded_like_the_sphere(
    gpu_ctx: moderngl.Context, tmp_path, shape: str
) -> None:
    prepared = prepare(smooth_sphere.scene(tmp_path, shape))
    frame = trace_camera(prepared, JITTER)
    cam = prepared.camera
    textures = CameraTextures(gpu_ctx, cam.width, cam.height)
    surface_pass = SurfacePass(gpu_ctx, ShaderLibrary(), prepared)
    try:
        textures.upload(frame.walk, prepared.media.sigma_t)
        extent = prepared.extent
        surface_pass.execute(cam, JITTER, textures, 1e-4 * extent, 1e4 * extent)
        gpu = surface_pass.read_radiance()[..., :3].reshape(-1, 3).astype(np.float64)
    finally:
        gpu_ctx.detect_framebuffer(0).use()
        surface_pass.release()
        textures.release()
    seen = np.isfinite(frame.walk.end_t)
    points = cam.position + frame.directions[seen] * frame.walk.end_t[seen, None]
    exact, keep = smooth_sphere.closed_form(points, frame.directions[seen])
    assert keep.sum() > 300
    unit = smooth_sphere.ALBEDO / np.pi * smooth_sphere.IRRADIANCE
    error = np.abs(gpu[seen][keep] - exact[keep]) / unit
    assert error.max() < TOLERANCE[shape], error.max()
    cpu = frame.surface[seen][keep]
    assert np.abs(gpu[seen][keep] - cpu).max() / unit.max() < 1e-4
