"""The uniforms of shaders/common/camera_ray.glsl for one pass's camera and jitter, and
the same pixel rays in the affine form the beam and grid-map passes read."""

from __future__ import annotations

import numpy as np

from beamviz.scene.camera import PinholeCamera


def pixel_ray_uniforms(camera: PinholeCamera, jitter: tuple[float, float]) -> dict:
    """Values that make the GPU's pixel rays equal camera.pixel_directions(jitter)."""
    lens = camera.lens_radius > 0
    return {
        "u_forward": tuple(camera.forward),
        "u_right_scaled": tuple(camera.right * camera.tan_half_fov * camera.aspect),
        "u_up_scaled": tuple(camera.up * camera.tan_half_fov),
        "u_jitter": tuple(jitter),
        "u_size": (float(camera.width), float(camera.height)),
        "u_lens_offset": tuple(camera.lens_offset),
        "u_focus_distance": float(camera.focus_distance) if lens else 0.0,
    }


def affine_ray_uniforms(camera: PinholeCamera, jitter: tuple[float, float]) -> dict:
    """u_ray_base, u_ray_dx, u_ray_dy of passes/beams.glsl (and, shifted to texel
    coordinates, of passes/grid_maps.glsl): the pixel ray's unnormalised
    direction as base + x dx + y dy in window coordinates (gl_FragCoord.xy), made in
    float64 from the same values as common/camera_ray.glsl's pixel_ray. That ray is affine
    in the window position, lens included (focus d - lens_offset), so the fragment needs
    two multiply-adds instead of pixel_ray's divisions and lens branch."""
    u = pixel_ray_uniforms(camera, jitter)
    forward, right, up = (np.asarray(u[k], np.float64) for k in
                          ("u_forward", "u_right_scaled", "u_up_scaled"))
    (jx, jy), (width, height) = u["u_jitter"], u["u_size"]
    # x = 2 (fx + jx) / W - 1, y = 1 - 2 (H - fy + jy) / H = 2 (fy - jy) / H - 1.
    base = forward - right - up + (2.0 * jx / width) * right - (2.0 * jy / height) * up
    dx, dy = (2.0 / width) * right, (2.0 / height) * up
    focus = u["u_focus_distance"]
    if focus > 0.0:
        base = focus * base - np.asarray(u["u_lens_offset"], np.float64)
        dx, dy = focus * dx, focus * dy
    return {"u_ray_base": tuple(base), "u_ray_dx": tuple(dx), "u_ray_dy": tuple(dy)}
