"""Interactive camera control for the viewer: orbit, pan, dolly and fly (pyrr rotations).

`ViewCamera` owns the eye, the orbit target and the world up vector, and turns mouse and key
input into new values of them. It never builds a `PinholeCamera` itself: `to_scene()` returns
an authored `beamviz.scene.model.Camera`, which goes through `prepare()` like any scene
camera, so a viewer frame and a headless render of the same camera see the same rays.

Conventions: angles in radians; distances in metres (scene units); positive yaw turns the
view to the left (counter-clockwise about world up seen from above), positive pitch raises
it. Orbit keeps the target fixed and moves the eye on a sphere around it; look (fly mode)
keeps the eye fixed and turns the target around it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pyrr

from beamviz.scene import model as m

#: The view direction stays at least this far (radians) from world up or down, so the camera
#: basis (forward × up) never degenerates; scene/load.py rejects a parallel `up` for the same
#: reason.
PITCH_LIMIT = math.radians(89.0)

#: The orbit distance never shrinks below this fraction of the scene camera's distance.
MIN_DISTANCE_FRACTION = 1e-3


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def _rotate(v: np.ndarray, axis: np.ndarray, angle: float) -> np.ndarray:
    """Rotate `v` (3,) about unit `axis` (3,) by `angle` radians (right-hand rule)."""
    mat = pyrr.matrix33.create_from_axis_rotation(np.asarray(axis, float), float(angle))
    return np.asarray(pyrr.matrix33.apply_to_vector(mat, np.asarray(v, float)), float)


@dataclass
class ViewCamera:
    """A movable camera.

    eye, target : (3,) float64 world positions, metres (target = orbit centre, look_at).
    world_up : (3,) unit float64, the scene camera's up vector (orbit yaw axis).
    fov : vertical field of view in degrees (as in `model.Camera`).
    step : fly distance per key press, metres.
    """

    eye: np.ndarray
    target: np.ndarray
    world_up: np.ndarray
    fov: float
    step: float
    min_distance: float

    @staticmethod
    def from_scene(camera: m.Camera) -> ViewCamera:
        eye = np.asarray(camera.position, float)
        target = np.asarray(camera.look_at, float)
        distance = float(np.linalg.norm(target - eye))
        return ViewCamera(eye.copy(), target.copy(), _unit(np.asarray(camera.up, float)),
                          float(camera.fov), step=0.05 * distance,
                          min_distance=MIN_DISTANCE_FRACTION * distance)

    def to_scene(self) -> m.Camera:
        """The authored camera for `prepare()` (plain Python floats, so it round-trips through
        JSON exactly)."""
        return m.Camera(position=tuple(float(x) for x in self.eye),  # type: ignore[arg-type]
                        look_at=tuple(float(x) for x in self.target),  # type: ignore[arg-type]
                        up=tuple(float(x) for x in self.world_up),  # type: ignore[arg-type]
                        fov=float(self.fov))

    # -- derived basis ---------------------------------------------------------------------

    @property
    def distance(self) -> float:
        return float(np.linalg.norm(self.target - self.eye))

    @property
    def forward(self) -> np.ndarray:
        return _unit(self.target - self.eye)

    @property
    def right(self) -> np.ndarray:
        return _unit(np.cross(self.forward, self.world_up))

    @property
    def up(self) -> np.ndarray:
        return np.cross(self.right, self.forward)

    def metres_per_pixel(self, window_height: int) -> float:
        """Size of one window pixel at the target's depth (pan follows the mouse there)."""
        return 2.0 * self.distance * math.tan(math.radians(self.fov) / 2) / max(window_height, 1)

    # -- moves -----------------------------------------------------------------------------

    def _turn(self, direction: np.ndarray, yaw: float, pitch: float) -> np.ndarray:
        """`direction` (unit) turned by yaw about world up, then pitch about the camera right
        axis, with the elevation clamped to ±PITCH_LIMIT."""
        d = _rotate(direction, self.world_up, yaw)
        elevation = math.asin(float(np.clip(d @ self.world_up, -1.0, 1.0)))
        pitch = float(np.clip(elevation + pitch, -PITCH_LIMIT, PITCH_LIMIT)) - elevation
        right = _unit(np.cross(d, self.world_up))
        return _unit(_rotate(d, right, pitch))

    def orbit(self, yaw: float, pitch: float) -> None:
        """Move the eye around the target (the target stays put)."""
        distance = self.distance
        view = self._turn(self.forward, yaw, pitch)
        self.eye = self.target - view * distance

    def look(self, yaw: float, pitch: float) -> None:
        """Turn the view around the eye (fly mode; the eye stays put)."""
        distance = self.distance
        self.target = self.eye + self._turn(self.forward, yaw, pitch) * distance

    def pan(self, dx: float, dy: float) -> None:
        """Slide eye and target sideways by dx metres (right) and dy metres (up)."""
        offset = self.right * dx + self.up * dy
        self.eye = self.eye + offset
        self.target = self.target + offset

    def dolly(self, factor: float) -> None:
        """Scale the eye-target distance by `factor` (< 1 moves closer), clamped."""
        distance = max(self.distance * factor, self.min_distance)
        self.eye = self.target - self.forward * distance

    def fly(self, forward: float, right: float, up: float) -> None:
        """Translate eye and target along the camera's forward, right and up axes (metres)."""
        offset = self.forward * forward + self.right * right + self.up * up
        self.eye = self.eye + offset
        self.target = self.target + offset
