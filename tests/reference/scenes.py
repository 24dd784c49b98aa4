"""Small scenes for the reference tier, as dicts (no files), chosen so that Mitsuba's path
tracer converges fast: lights outside the media, the camera outside, 32×32 films."""

from __future__ import annotations

from typing import Any

from tests.scenes import build  # noqa: F401  (re-exported: the tests call scenes.build)

# A spot light above a box of fog shines down into it; its cone is fully inside the box
# top, and a diffuse floor inside the fog (with a small block on the left) catches the light.
# Forward scattering (g = 0.5) and chromatic σs, max_bounces = 0 (exact single scattering).
SPOT_INTO_FOG: dict[str, Any] = {
    "film": {"width": 32, "height": 32},
    "camera": {"position": [0.0, 0.5, 4.0], "look_at": [0.0, 0.3, 0.0], "fov": 45},
    "render": {"passes": 64, "beams_per_pass": 20000, "radius": 0.03, "alpha": 0.8,
               "max_bounces": 0, "seed": 3},
    "light": [{"type": "spot", "position": [0.3, 2.5, 0.2], "direction": [-0.1, -1.0, 0.0],
               "cone_angle": 25, "power": [30.0, 25.0, 20.0]}],
    "medium": [{"name": "fog", "type": "homogeneous", "sigma_a": [0.05, 0.05, 0.05],
                "sigma_s": [0.5, 0.4, 0.3], "g": 0.5,
                "box": {"min": [-1.0, -1.0, -1.0], "max": [1.0, 1.5, 1.0]}}],
    "shape": [
        {"type": "quad", "center": [0.0, -0.8, 0.0], "normal": [0.0, 1.0, 0.0],
         "size": [1.8, 1.8], "material": {"type": "diffuse", "albedo": [0.7, 0.6, 0.5]}},
        {"type": "box", "min": [-0.35, -0.8, -0.1], "max": [-0.05, -0.4, 0.2],
         "material": {"type": "diffuse", "albedo": [0.2, 0.5, 0.8]}},
    ],
}

# Fog bounded by a sphere (null surface, interior medium) lit by a point light outside it;
# backward scattering (g = -0.3).
POINT_FOG_SPHERE: dict[str, Any] = {
    "film": {"width": 32, "height": 32},
    "camera": {"position": [0.0, 0.0, 3.5], "look_at": [0.0, 0.0, 0.0], "fov": 40},
    "render": {"passes": 64, "beams_per_pass": 20000, "radius": 0.03, "alpha": 0.8,
               "max_bounces": 0, "seed": 5},
    "light": [{"type": "point", "position": [1.6, 0.9, 1.2], "power": [40.0, 40.0, 40.0]}],
    "medium": [{"name": "smoke", "type": "homogeneous", "sigma_a": [0.1, 0.1, 0.1],
                "sigma_s": [1.5, 1.2, 0.9], "g": -0.3}],
    "shape": [{"type": "sphere", "center": [0.0, 0.0, 0.0], "radius": 0.9,
               "interior": "smoke", "material": {"type": "null"}}],
}

# Multiple scattering: the spot into a fog box with nothing else, max_bounces = 4.
SPOT_MULTIPLE: dict[str, Any] = {
    "film": {"width": 32, "height": 32},
    "camera": {"position": [0.0, 0.3, 4.0], "look_at": [0.0, 0.2, 0.0], "fov": 45},
    "render": {"passes": 64, "beams_per_pass": 10000, "radius": 0.03, "alpha": 0.8,
               "max_bounces": 4, "seed": 9},
    "light": [{"type": "spot", "position": [0.0, 2.2, 0.0], "direction": [0.0, -1.0, 0.0],
               "cone_angle": 20, "power": [30.0, 30.0, 30.0]}],
    "medium": [{"name": "fog", "type": "homogeneous", "sigma_a": [0.05, 0.05, 0.05],
                "sigma_s": [0.9, 0.9, 0.9], "g": 0.3,
                "box": {"min": [-1.0, -1.0, -1.0], "max": [1.0, 1.2, 1.0]}}],
}

# The spot into a box of procedural smoke (a grid medium: delta tracking, density read at the
# blur point, ray-marched transmittance) with a diffuse floor below it; chromatic albedo with
# grey extinction, single scattering.
SPOT_INTO_SMOKE: dict[str, Any] = {
    "film": {"width": 32, "height": 32},
    "camera": {"position": [0.0, 0.5, 4.0], "look_at": [0.0, 0.3, 0.0], "fov": 45},
    "render": {"passes": 64, "beams_per_pass": 20000, "radius": 0.03, "alpha": 0.8,
               "max_bounces": 0, "seed": 4, "dsm_resolution": 32, "dsm_slices": 32},
    "light": [{"type": "spot", "position": [0.2, 2.5, 0.1], "direction": [-0.1, -1.0, 0.0],
               "cone_angle": 25, "power": [30.0, 25.0, 20.0]}],
    "medium": [{"name": "smoke", "type": "grid", "sigma_a": [0.2, 0.3, 0.4],
                "sigma_s": [1.0, 0.9, 0.8], "g": 0.3,
                "box": {"min": [-1.0, -1.0, -1.0], "max": [1.0, 1.5, 1.0]},
                "noise": {"seed": 3, "resolution": [16, 16, 16], "frequency": 2.0,
                          "octaves": 2, "threshold": 0.2}}],
    "shape": [
        {"type": "quad", "center": [0.0, -1.2, 0.0], "normal": [0.0, 1.0, 0.0],
         "size": [3.0, 3.0], "material": {"type": "diffuse", "albedo": [0.7, 0.6, 0.5]}},
    ],
}

# No medium: direct light only, on a floor with an asymmetric arrangement (a tall block on
# the left, a low one at the back right) lit by an off-centre spot and a point light. Checks
# the spot's intensity and hard edge, the point light, and the image orientation.
DIRECT_ASYMMETRIC: dict[str, Any] = {
    "film": {"width": 32, "height": 24},
    "camera": {"position": [0.4, 2.0, 3.5], "look_at": [0.0, 0.0, 0.0], "fov": 40},
    "render": {"passes": 64, "beams_per_pass": 1000, "radius": 0.03, "alpha": 0.8,
               "max_bounces": 0, "seed": 1},
    "light": [
        {"type": "spot", "position": [-0.6, 2.0, 0.3], "direction": [0.2, -1.0, -0.1],
         "cone_angle": 30, "power": [20.0, 20.0, 20.0]},
        {"type": "point", "position": [1.2, 0.8, 0.9], "power": [6.0, 3.0, 1.5]},
    ],
    "shape": [
        {"type": "quad", "center": [0.0, 0.0, 0.0], "normal": [0.0, 1.0, 0.0],
         "size": [3.0, 2.0], "tangent": [1.0, 0.0, 0.0],
         "material": {"type": "diffuse", "albedo": [0.8, 0.8, 0.8]}},
        {"type": "box", "min": [-0.9, 0.0, -0.2], "max": [-0.6, 0.8, 0.1],
         "material": {"type": "diffuse", "albedo": [0.8, 0.3, 0.2]}},
        {"type": "box", "min": [0.3, 0.0, -0.6], "max": [0.8, 0.25, -0.3],
         "material": {"type": "diffuse", "albedo": [0.2, 0.4, 0.8]}},
    ],
}
