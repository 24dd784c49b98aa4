"""The uniforms of shaders/common/camera_ray.glsl for one pass's camera and jitter."""

from __future__ import annotations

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
