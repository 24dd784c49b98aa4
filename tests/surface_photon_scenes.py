"""Surface photon test scenes (built in code) and the caustic's analytic radiance.

CAUSTIC_BOX: a closed diffuse room [-1, 1] × [0, 2] × [-1, 1]; a spot light at (0, 0.8, 0)
points straight up at a mirror quad (1 m × 1 m, facing down) at y = 1.9, whose footprint of
the cone (radius 1.1 tan 12° = 0.23 m) it holds entirely; the reflected cone lands on the
floor as a caustic disc of radius 3 tan 12° = 0.64 m. No light reaches any diffuse surface
directly (the cone meets only the mirror), so with max_bounces = 1 the floor's radiance is
the caustic alone: the light of the virtual spot S' = (0, 3, 0) (S mirrored in y = 1.9;
mirror reflectance 1) inside its downward cone,

    E(x) = I cos θ / |x − S'|²,  I = Φ / (2π (1 − cos 12°)),  L = (albedo/π) E.
"""

from __future__ import annotations

import copy
from typing import Any

import numpy as np

from beamviz.scene.load import scene_from_dict
from beamviz.scene.model import Scene

CONE_ANGLE = 12.0  # degrees
POWER = 10.0  # W per channel
ALBEDO = 0.5
FLOOR_TOLERANCE = 1e-5  # m: Embree's float32 hits lie within ~1e-7 m of the floor
VIRTUAL_LIGHT = np.array([0.0, 3.0, 0.0])  # the spot at y = 0.8 mirrored in the plane y = 1.9

CAUSTIC_BOX: dict[str, Any] = {
    "film": {"width": 40, "height": 40},
    "camera": {"position": [0.0, 1.6, 0.95], "look_at": [0.0, 0.0, -0.1], "fov": 60},
    "render": {"passes": 4, "beams_per_pass": 20000, "max_bounces": 1, "seed": 3,
               "jitter": False},
    "light": [{"type": "spot", "position": [0.0, 0.8, 0.0], "direction": [0.0, 1.0, 0.0],
               "cone_angle": CONE_ANGLE, "power": [POWER, POWER, POWER]}],
    "shape": [
        {"type": "box", "min": [-1.0, 0.0, -1.0], "max": [1.0, 2.0, 1.0],
         "material": {"type": "diffuse", "albedo": [ALBEDO, ALBEDO, ALBEDO]}},
        {"type": "quad", "center": [0.0, 1.9, 0.0], "normal": [0.0, -1.0, 0.0],
         "size": [1.0, 1.0], "material": {"type": "mirror"}},
    ],
}


def caustic_box(**render: Any) -> Scene:
    data = copy.deepcopy(CAUSTIC_BOX)
    data["render"].update(render)
    return scene_from_dict(data)


def caustic_radiance(points: np.ndarray, *, inner_angle: float = CONE_ANGLE) -> tuple[
        np.ndarray, np.ndarray]:
    """Analytic floor radiance (N,) at world points (N, 3) and the mask (N,) of floor points
    seen from S' within `inner_angle` degrees of straight down (the caustic's interior)."""
    d = points - VIRTUAL_LIGHT
    dist = np.linalg.norm(d, axis=1)
    cos = -d[:, 1] / dist
    floor = np.abs(points[:, 1]) < FLOOR_TOLERANCE
    intensity = POWER / (2.0 * np.pi * (1.0 - np.cos(np.radians(CONE_ANGLE))))
    inside = floor & (cos >= np.cos(np.radians(CONE_ANGLE)))
    radiance = np.where(inside, ALBEDO / np.pi * intensity * cos / dist**2, 0.0)
    return radiance, floor & (cos >= np.cos(np.radians(inner_angle)))
