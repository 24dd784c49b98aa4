"""Orbit, look, pan, dolly and fly move the camera as documented and keep it valid."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from beamviz.scene import model as m
from beamviz.scene.camera import PinholeCamera
from beamviz.viewer.camera_control import PITCH_LIMIT, ViewCamera

SCENE_CAMERA = m.Camera(position=(0.0, 1.0, 4.0), look_at=(0.0, 0.9, 0.0), up=(0.0, 1.0, 0.0),
                        fov=40.0)


def _camera() -> ViewCamera:
    return ViewCamera.from_scene(SCENE_CAMERA)


def test_round_trip_is_exact_through_json() -> None:
    cam = _camera()
    assert cam.to_scene() == SCENE_CAMERA
    cam.orbit(0.3, -0.2)
    authored = cam.to_scene()
    restored = m.Camera(**{k: (tuple(v) if isinstance(v, list) else v)
                           for k, v in json.loads(json.dumps(authored.__dict__)).items()})
    assert restored == authored


def test_orbit_keeps_target_and_distance() -> None:
    cam = _camera()
    target, distance = cam.target.copy(), cam.distance
    cam.orbit(0.5, 0.25)
    np.testing.assert_array_equal(cam.target, target)
    assert cam.distance == pytest.approx(distance, rel=1e-12)
    assert not np.allclose(cam.eye, SCENE_CAMERA.position)


def test_positive_yaw_turns_left_and_positive_pitch_raises() -> None:
    cam = _camera()
    right, up = cam.right.copy(), cam.up.copy()
    cam.look(0.1, 0.0)
    assert cam.forward @ right < 0  # turned left
    cam = _camera()
    cam.look(0.0, 0.1)
    assert cam.forward @ up > 0  # looks higher


def test_pitch_is_clamped_below_the_pole() -> None:
    cam = _camera()
    cam.orbit(0.0, 10.0)
    elevation = math.asin(float(cam.forward @ cam.world_up))
    assert elevation == pytest.approx(PITCH_LIMIT)
    # The camera is still valid for prepare: a proper orthonormal basis.
    pinhole = PinholeCamera.from_scene(cam.to_scene(), m.Film(8, 8))
    assert np.isfinite(pinhole.right).all() and abs(pinhole.right @ pinhole.forward) < 1e-12


def test_look_keeps_the_eye() -> None:
    cam = _camera()
    eye = cam.eye.copy()
    cam.look(0.4, -0.3)
    np.testing.assert_array_equal(cam.eye, eye)


def test_pan_and_fly_translate_eye_and_target_together() -> None:
    cam = _camera()
    forward = cam.forward.copy()
    cam.pan(0.2, -0.1)
    np.testing.assert_allclose(cam.target - cam.eye, np.subtract(SCENE_CAMERA.look_at,
                                                                 SCENE_CAMERA.position))
    np.testing.assert_allclose(cam.forward, forward)
    eye = cam.eye.copy()
    cam.fly(1.0, 0.0, 0.0)
    np.testing.assert_allclose(cam.eye - eye, forward)


def test_dolly_scales_distance_and_stops_short_of_the_target() -> None:
    cam = _camera()
    d = cam.distance
    cam.dolly(0.5)
    assert cam.distance == pytest.approx(0.5 * d)
    cam.dolly(1e-9)
    assert cam.distance == pytest.approx(cam.min_distance)
    assert cam.distance > 0


def test_metres_per_pixel_spans_the_view_at_the_target() -> None:
    cam = _camera()
    height = 400
    assert cam.metres_per_pixel(height) * height == pytest.approx(
        2 * cam.distance * math.tan(math.radians(cam.fov) / 2))
