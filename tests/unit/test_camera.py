"""The camera's matrices against its rays: what the GPU rasterizes is where the CPU traces."""

from __future__ import annotations

import numpy as np
import pytest

from beamviz.scene import model as m
from beamviz.scene.camera import PinholeCamera


def _camera(lens_radius: float) -> PinholeCamera:
    camera = m.Camera(position=(3.0, -2.0, 7.5), look_at=(0.5, 0.2, -1.0), up=(0.0, 1.0, 0.0),
                      fov=35.0, lens_radius=lens_radius, focus_distance=2.5)
    pinhole = PinholeCamera.from_scene(camera, m.Film(width=7, height=5))
    return pinhole.with_lens_sample(0.7, 0.3) if lens_radius else pinhole


@pytest.mark.parametrize("lens_radius", [0.0, 0.2])
def test_points_on_pixel_rays_project_to_the_pixel_centres(lens_radius) -> None:
    cam = _camera(lens_radius)
    jitter = (0.31, -0.42)
    near, far = 0.01, 100.0
    rays = cam.pixel_directions(jitter)
    rows, cols = np.divmod(np.arange(cam.width * cam.height), cam.width)
    to_clip = cam.projection(near, far, jitter) @ cam.world_to_view()
    relative = cam.world_to_clip_camera_relative(near, far, jitter)
    for distance in (0.5, 3.0, 40.0):
        points = cam.position + distance * rays
        for clip in (to_clip @ np.c_[points, np.ones(len(points))].T,
                     relative @ np.c_[points - cam.position, np.ones(len(points))].T):
            ndc = clip[:3] / clip[3]
            np.testing.assert_allclose((ndc[0] + 1) / 2 * cam.width, cols + 0.5, atol=1e-9)
            np.testing.assert_allclose((1 - ndc[1]) / 2 * cam.height, rows + 0.5, atol=1e-9)
            assert np.all(np.abs(ndc[2]) < 1)  # inside the depth range


def test_world_to_view_puts_the_eye_at_the_origin_looking_down_minus_z() -> None:
    cam = _camera(0.0)
    view = cam.world_to_view()
    np.testing.assert_allclose(view @ np.r_[cam.position, 1.0], [0, 0, 0, 1], atol=1e-12)
    np.testing.assert_allclose(view[:3, :3] @ cam.forward, [0, 0, -1], atol=1e-12)
    np.testing.assert_allclose(view[:3, :3] @ cam.up, [0, 1, 0], atol=1e-12)
