"""Looking up a sunbeam: the camera on the axis of a collimated beam in fog, with a narrow
field of view, so that every pixel ray is within a few tenths of a degree of the beams.
Near-parallel pairs (sin²θ < PARALLEL_EPS, the central pixels) once got no light at all."""

from __future__ import annotations

import numpy as np

from beamviz.scene.load import scene_from_dict
from tests.analytic import ray_box_exit, single_scattering_sunbeam
from tests.scenes import FOG_BOX, with_changes

PIXEL_DEGREES = 0.0625  # the central 6×6 pixels are within 0.18° (sin²θ = 1e-5) of the axis
EYE, APERTURE, APERTURE_RADIUS = (0.0, -2.0, 0.0), (0.0, 2.0, 0.0), 0.3
IRRADIANCE = (2.0, 2.0, 2.0)
# 64 passes of 16 000 paths bring every 4×4-pixel block within 1.6 % of the quadrature on
# this seed (the beams' sampling noise); the dropped pairs once left the centre at −100 %.
BEAMS, PASSES, TOLERANCE = 16_000, 64, 0.03


def sunbeam_scene(g: float, **options):
    """`sunbeam_dict` as a Scene."""
    return scene_from_dict(sunbeam_dict(g, **options))


def sunbeam_dict(g: float, *, looking_up: bool = True, beams: int = 4000, size: int = 16):
    """A directional light down -y through a disk at y = 2; the eye on the axis at y = -2,
    looking up the beam (the forward peak) or, with `looking_up=False`, from inside the beam
    near the disk, down along it (the backward peak); size × size pixels of PIXEL_DEGREES."""
    eye, look = (EYE, (0.0, 0.0, 0.0)) if looking_up else ((0.0, 1.5, 0.0), (0.0, -2.0, 0.0))
    return with_changes(FOG_BOX, **{
        "film.width": size, "film.height": size,
        "camera.position": list(eye), "camera.look_at": list(look), "camera.up": [0, 0, 1],
        "camera.fov": size * PIXEL_DEGREES,
        "light.0": {"type": "directional", "direction": [0.0, -1.0, 0.0],
                    "irradiance": list(IRRADIANCE),
                    "aperture": {"center": list(APERTURE), "radius": APERTURE_RADIUS}},
        "medium.0.g": g, "medium.0.sigma_s": [0.4, 0.3, 0.2],
        "render.beams_per_pass": beams, "render.radius": 0.08, "render.alpha": 0.8})


def sunbeam_reference(prepared) -> np.ndarray:
    """The quadrature of `single_scattering_sunbeam` for every pixel centre."""
    cam = prepared.camera
    dirs = cam.pixel_directions()
    media = prepared.media
    # Up the beam the lit part ends at the disk's plane, down it where the fog box ends.
    up = dirs[:, 1] > 0
    with np.errstate(divide="ignore"):
        t_end = np.where(up, (APERTURE[1] - cam.position[1]) / dirs[:, 1],
                         ray_box_exit(cam.position, dirs, (-4.0,) * 3, (4.0,) * 3))
    ref = single_scattering_sunbeam(cam.position, dirs, t_end, (0.0, -1.0, 0.0),
                                    IRRADIANCE, APERTURE, APERTURE_RADIUS, media.sigma_s[0],
                                    media.sigma_t[0], float(media.g[0]))
    return ref.reshape(cam.height, cam.width, 3)


def block_errors(image: np.ndarray, reference: np.ndarray, block: int = 4) -> np.ndarray:
    """Relative error of each block × block mean (all channels pooled)."""
    h, w = image.shape[:2]

    def means(x):
        return x.reshape(h // block, block, w // block, block, 3).mean(axis=(1, 3, 4))
    return means(image) / means(reference) - 1.0
