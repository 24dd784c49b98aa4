"""Independent reference values: closed forms and 1D quadrature (no beamviz estimator code).

`single_scattering_point_light` integrates, for each camera ray x(t) = eye + t ω,
    L = ∫_0^s σs f(cos θ(t)) I e^{-σt d(t)} / d(t)² e^{-σt t} dt,   d(t) = |x(t) - x_light|,
with cos θ = ω_in·ω_out, ω_in = (x - x_light)/d and ω_out = -ω (towards the eye), by
Gauss–Legendre quadrature split at the ray's closest approach to the light.
"""

from __future__ import annotations

from functools import cache

import numpy as np


def hg(cos: np.ndarray, g: float) -> np.ndarray:
    """Textbook Henyey–Greenstein, normalised over the sphere."""
    return (1 - g * g) / (4 * np.pi * (1 + g * g - 2 * g * cos) ** 1.5)


def fibonacci_sphere(n: int) -> np.ndarray:
    """n unit vectors (n, 3) spread evenly over the sphere (a Fibonacci lattice)."""
    i = np.arange(n) + 0.5
    z = 1 - 2 * i / n
    phi = np.pi * (1 + 5**0.5) * i
    s = np.sqrt(1 - z * z)
    return np.stack([s * np.cos(phi), s * np.sin(phi), z], axis=1)


def ray_box_exit(eye: np.ndarray, dirs: np.ndarray, lo, hi) -> np.ndarray:
    """Distance (N,) from an eye inside the box to where each ray leaves it."""
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = (np.asarray(lo) - eye) / dirs
        t2 = (np.asarray(hi) - eye) / dirs
    far = np.where(np.isnan(t1), np.inf, np.maximum(t1, t2))
    return np.min(far, axis=1)


def single_scattering_point_light(eye, dirs, t_end, light_pos, intensity, sigma_s, sigma_t,
                                  g, nodes: int = 600) -> np.ndarray:
    """Medium radiance (N, 3) of single scattering from an isotropic point light."""
    x, w = _gauss_legendre(nodes)
    out = np.zeros((len(dirs), 3))
    for k, (d, s) in enumerate(zip(dirs, t_end, strict=True)):
        t_close = np.clip(np.dot(np.asarray(light_pos) - eye, d), 0.0, s)
        total = np.zeros(3)
        for a, b in ((0.0, t_close), (t_close, s)):
            if b <= a:
                continue
            t = 0.5 * (b - a) * x + 0.5 * (b + a)
            p = eye + t[:, None] * d
            to_p = p - light_pos
            dist = np.linalg.norm(to_p, axis=1)
            cos = (to_p / dist[:, None]) @ (-d)
            f = hg(cos, g)
            tr = np.exp(-np.outer(dist + t, sigma_t))
            integrand = (sigma_s[None, :] * intensity[None, :] * (f / dist**2)[:, None] * tr)
            total += 0.5 * (b - a) * (w @ integrand)
        out[k] = total
    return out


@cache
def _gauss_legendre(nodes: int) -> tuple[np.ndarray, np.ndarray]:
    """Nodes and weights on [-1, 1] (costly to make for hundreds of nodes, so kept)."""
    return np.polynomial.legendre.leggauss(nodes)


def single_scattering_scene(g: float):
    """The fog box with the light just outside the field of view (every ray passes ≥ 0.35 m
    from it), single scattering only, chromatic σs."""
    from tests.scenes import fog_box

    return fog_box(**{"camera.position": [0.0, 1.5, 3.0], "camera.look_at": [0.0, 1.5, 0.0],
                      "medium.0.g": g, "medium.0.sigma_s": [0.4, 0.3, 0.2],
                      "render.beams_per_pass": 40000, "render.radius": 0.05})


def single_scattering_reference(prepared, g: float) -> np.ndarray:
    cam = prepared.camera
    dirs = cam.pixel_directions()
    exit_t = ray_box_exit(cam.position, dirs, (-4.0,) * 3, (4.0,) * 3)
    ref = single_scattering_point_light(cam.position, dirs, exit_t, np.zeros(3),
                                        prepared.lights.intensity[0], prepared.media.sigma_s[0],
                                        prepared.media.sigma_t[0], g)
    return ref.reshape(cam.height, cam.width, 3)


def _block_means(img):
    h, w = img.shape[:2]
    return img.reshape(4, h // 4, 4, w // 4, 3).mean(axis=(1, 3))


def check_single_scattering_convergence(renderer, g: float) -> None:
    """Within 3 % on every 4×4 block of pixels (2 % overall) after 48 passes, and the
    per-pixel RMS error at least 40 % below that of 3 passes."""
    ref = single_scattering_reference(renderer.prepared, g)
    renderer.run(3)
    early = np.sqrt(np.mean((renderer.image / ref - 1.0) ** 2))
    renderer.run(48)
    img = renderer.image
    late = np.sqrt(np.mean((img / ref - 1.0) ** 2))
    blocks = _block_means(img) / _block_means(ref) - 1.0
    assert np.abs(blocks).max() < 0.03, f"block errors {blocks.max():.4f} / {blocks.min():.4f}"
    overall = img.mean(axis=(0, 1)) / ref.mean(axis=(0, 1)) - 1.0
    assert np.abs(overall).max() < 0.02, overall
    assert late < 0.6 * early, (early, late)


def single_scattering_sunbeam(eye, dirs, t_end, light_dir, irradiance, aperture_center,
                              aperture_radius, sigma_s, sigma_t, g,
                              nodes: int = 400) -> np.ndarray:
    """Medium radiance (N, 3) of single scattering from a directional light through an
    aperture disk, for rays from an `eye` inside the lit cylinder, in one homogeneous medium:
    L = ∫ σs f(ω_l·(-ω)) E e^{-σt h(t)} e^{-σt t} dt, h = distance travelled by the light
    since the disk, over t in [0, t_end] (N,), by Gauss–Legendre. Every ray must stay inside
    the lit cylinder over that range (checked): t_end is where it crosses the disk's plane,
    or leaves the medium."""
    light_dir = np.asarray(light_dir, float) / np.linalg.norm(light_dir)
    center = np.asarray(aperture_center, float)
    x, w = np.polynomial.legendre.leggauss(nodes)
    out = np.zeros((len(dirs), 3))
    for k, (d, end) in enumerate(zip(dirs, t_end, strict=True)):
        t = 0.5 * end * (x + 1.0)
        p = eye + t[:, None] * d
        h = (p - center) @ light_dir
        lateral = np.linalg.norm((p - center) - h[:, None] * light_dir, axis=1)
        assert np.all(lateral < aperture_radius) and np.all(h >= 0), "ray leaves the beam"
        f = hg(np.dot(light_dir, -d), g)
        tr = np.exp(-np.outer(h + t, sigma_t))
        out[k] = 0.5 * end * (w @ (f * tr)) * np.asarray(sigma_s) * np.asarray(irradiance)
    return out
