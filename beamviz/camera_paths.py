"""Specular camera paths (docs/theory.md §12): camera rays continued through mirrors and
dielectrics.

A pixel ray that ends on a mirror or a dielectric goes on as a new segment, up to
`render.camera_depth` specular events. A mirror reflects it (throughput × 1). A dielectric
reflects it with the Fresnel probability F and refracts it otherwise, one branch per pass
and pixel drawn from the pass's STREAM_CAMERA_PATHS stream: the sampled choice keeps the
throughput unchanged, so the progressive average converges to the F / (1 − F) mix, and a
path stays one segment per event (splitting both branches would cost 2^depth segments per
pixel inside a glass ball). Refraction from index n_i into n_t scales the radiance carried
back by (n_i/n_t)² (radiance/n² is invariant along rays; photons keep their flux).

Every segment then gets what a primary segment gets: the Beam×Beam 1D medium estimate from
the pass's beams along it, the transmittance of all earlier segments (the media inside glass
and water included), and at a diffuse end surface the direct light with shadows plus the
surface photons. Both backends add this image to their primary one (the GPU keeps its
rasterized primary segments: the course's hybrid "CPU camera tracing").
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from beamviz.beams import BeamBatch, SurfacePhotonBatch
from beamviz.estimators import bb1d
from beamviz.estimators.surface_direct import direct_radiance
from beamviz.estimators.surface_photons import photon_radiance
from beamviz.hetero.depth_table import DepthTable, march_table
from beamviz.plan import plan_for
from beamviz.progressive import relative_widths
from beamviz.raycast import MISS
from beamviz.scene.prepare import DIELECTRIC, MIRROR, PreparedScene
from beamviz.shoot.media import exp_neg
from beamviz.shoot.rng import STREAM_CAMERA_PATHS, pass_rng
from beamviz.shoot.surfaces import fresnel_dielectric, reflect
from beamviz.shoot.tracking import march_step
from beamviz.tracing import Walk, walk

MAX_NUDGE = 100.0  # a grazing segment starts at most this many ray epsilons along its line


@dataclass(frozen=True)
class Segments:
    """The camera segments after one more specular event, for the pixels still going.

    pixel : (S,) int, the pixel each segment belongs to.
    origins, directions : (S, 3) float64, where the segment leaves the surface, unit direction.
    walk : the segments' media and end surfaces.
    weight : (S, 3) radiance weight back to the eye: the transmittance of the earlier
        segments times (n_i/n_t)² per refraction.
    grid_depth : the segments' ray-marched optical depth through grid media (None without).
    """

    pixel: np.ndarray
    origins: np.ndarray
    directions: np.ndarray
    walk: Walk
    weight: np.ndarray
    grid_depth: DepthTable | None


def ends_on_specular(prepared: PreparedScene, walk_: Walk) -> np.ndarray:
    """(N,) bool: the rays whose walk ends on a mirror or a dielectric."""
    hit = walk_.end_triangle != MISS
    surf = prepared.triangle_surface[np.where(hit, walk_.end_triangle, 0)]
    return hit & np.isin(prepared.surfaces.kind[surf], (MIRROR, DIELECTRIC))


def trace_paths(prepared: PreparedScene, origins: np.ndarray, directions: np.ndarray,
                primary: Walk, primary_depth: DepthTable | None, rng: np.random.Generator,
                *, march_offset: float = 0.5) -> list[Segments]:
    """The segments after each specular event (one `Segments` per event, at most
    `camera_depth`) of rays from `origins` (3,) or (N, 3) along `directions` (N, 3) whose
    first walk is `primary` (optical depth through grids `primary_depth`)."""
    n = len(directions)
    pixel = np.arange(n)
    origins = np.broadcast_to(np.asarray(origins, float), (n, 3))
    weight = np.ones((n, 3))
    current, depth = primary, primary_depth
    media = prepared.media
    levels: list[Segments] = []
    for _ in range(prepared.settings.camera_depth):
        go = np.flatnonzero(ends_on_specular(prepared, current))
        if len(go) == 0:
            break
        d = directions[go]
        end_t = current.end_t[go]
        tau = current.optical_depth(media.sigma_t_uniform,
                                    np.where(np.isfinite(current.end_t), current.end_t, 0.0))[go]
        if depth is not None:
            tau += depth.at(go, end_t)[:, None]
        w = weight[go] * exp_neg(tau)
        tri = current.end_triangle[go]
        surf = prepared.triangle_surface[tri]
        normal = prepared.triangle_normal[tri]
        point = origins[go] + d * end_t[:, None]
        new_dir, scale = _scatter(prepared, d, normal, surf, rng)
        w *= scale[:, None]
        cos = np.einsum("nc,nc->n", normal, new_dir)
        seg_walk = _walk_from_surface(prepared, point, new_dir, surf, cos)
        seg_depth = None
        if media.heterogeneous.any():
            seg_depth = march_table(media, point, new_dir, seg_walk.end_t,
                                    step=march_step(media), offset=march_offset)
        pixel, origins, directions, weight = pixel[go], point, new_dir, w
        current, depth = seg_walk, seg_depth
        levels.append(Segments(pixel, point, new_dir, seg_walk, w, seg_depth))
    return levels


def _walk_from_surface(prepared: PreparedScene, point: np.ndarray, d: np.ndarray,
                       surf: np.ndarray, cos: np.ndarray) -> Walk:
    """The walk of rays leaving `surf` at `point` along `d` (cos = d·normal), measured from
    the point itself: the ray is cast from a little way along its own line (ray_epsilon off
    the surface, at most MAX_NUDGE ray epsilons along the line at grazing angles), so a
    segment lies on the exact continuation of its ray, and the skipped piece is given back
    to the first interval."""
    eps = prepared.ray_epsilon
    nudge = eps / np.maximum(np.abs(cos), 1.0 / MAX_NUDGE)
    start = point + d * nudge[:, None]
    medium = prepared.medium_across(surf, cos > 0, start)
    w = walk(prepared, start, d, medium)
    boundary = w.boundary_t.copy()
    boundary[:, 1:] += nudge[:, None]
    return Walk(boundary, w.medium, w.end_t + nudge, w.end_triangle)


def _scatter(prepared: PreparedScene, d: np.ndarray, normal: np.ndarray, surf: np.ndarray,
             rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """New directions (N, 3) at mirrors and dielectrics, and the radiance scale (N,) of each
    event: 1 for a reflection, (n_i/n_t)² for a refraction (module docstring)."""
    kinds = prepared.surfaces.kind[surf]
    entering = np.einsum("nc,nc->n", d, normal) < 0
    n_f = np.where(entering[:, None], normal, -normal)  # faces the incoming ray
    out = reflect(d, n_f)
    scale = np.ones(len(d))
    glass = np.flatnonzero(kinds == DIELECTRIC)
    u = rng.random(len(glass))  # one draw per dielectric event, whatever the branch
    if len(glass):
        ior = prepared.surfaces.ior[surf[glass]]
        eta = np.where(entering[glass], 1.0 / ior, ior)  # n_i / n_t
        cos_i = -np.einsum("nc,nc->n", d[glass], n_f[glass])
        refract = u >= fresnel_dielectric(cos_i, eta)
        sin2_t = eta * eta * np.maximum(0.0, 1.0 - cos_i * cos_i)
        cos_t = np.sqrt(np.maximum(0.0, 1.0 - sin2_t))
        wt = eta[:, None] * d[glass] + (eta * cos_i - cos_t)[:, None] * n_f[glass]
        wt /= np.linalg.norm(wt, axis=1, keepdims=True)
        out[glass] = np.where(refract[:, None], wt, out[glass])
        scale[glass] = np.where(refract, eta * eta, 1.0)
    return out, scale


def path_radiance(prepared: PreparedScene, levels: list[Segments], n_pixels: int,
                  beams: BeamBatch, radius: float, *, parallel_radius: float | None,
                  surface_photons: SurfacePhotonBatch | None = None,
                  surface_radius: float = 0.0, shadow_offset: float = 0.5) -> np.ndarray:
    """Radiance (n_pixels, 3) the segments bring back to the eye: the medium estimate along
    each, and the light of the diffuse surface it ends on, times its weight."""
    out = np.zeros((n_pixels, 3))
    if not levels:
        return out
    media, s = prepared.media, prepared.settings
    # Without grids the segments of every event are evaluated at once (one index per pass).
    batches = [joined(levels)] if all(seg.grid_depth is None for seg in levels) else levels
    widths = relative_widths(beams, s)
    for seg in batches:
        light = bb1d.medium_radiance(seg.origins, seg.directions, seg.walk, beams, media,
                                     radius, s.kernel, seg.grid_depth,
                                     parallel_radius=parallel_radius,
                                     widths=widths)
        end = np.where(np.isfinite(seg.walk.end_t), seg.walk.end_t, 0.0)
        points = seg.origins + seg.directions * end[:, None]
        surface = direct_radiance(prepared, points, seg.walk.end_triangle, seg.directions,
                                  march_offset=shadow_offset)
        if surface_photons is not None and len(surface_photons):
            surface += photon_radiance(prepared, points, seg.walk.end_triangle,
                                       seg.directions, surface_photons, surface_radius,
                                       s.kernel)
        tau = seg.walk.optical_depth(media.sigma_t_uniform, end)
        if seg.grid_depth is not None:
            tau += seg.grid_depth.at(np.arange(len(end)), end)[:, None]
        light += surface * exp_neg(tau)
        np.add.at(out, seg.pixel, light * seg.weight)
    return out


def joined(levels: list[Segments]) -> Segments:
    """The segments of several events as one set (no grid media)."""
    def cat(get):
        return np.concatenate([get(seg) for seg in levels])
    w = Walk(cat(lambda x: x.walk.boundary_t), cat(lambda x: x.walk.medium),
             cat(lambda x: x.walk.end_t), cat(lambda x: x.walk.end_triangle))
    return Segments(cat(lambda x: x.pixel), cat(lambda x: x.origins),
                    cat(lambda x: x.directions), w, cat(lambda x: x.weight), None)


def check_estimator(estimator: str, prepared: PreparedScene) -> None:
    """ValueError where the plan follows camera paths but `estimator` cannot: only Beam×Beam
    1D evaluates segments that do not start at the eye."""
    if estimator != "bb1d" and plan_for(prepared).camera_paths.on:
        raise ValueError(f"estimator {estimator!r} does not follow camera paths through "
                         "mirrors and dielectrics; use bb1d, or set render.camera_depth = 0")


def specular_image(prepared: PreparedScene, eye: np.ndarray, directions: np.ndarray,
                   primary: Walk, primary_depth: DepthTable | None, pass_index: int,
                   beams: BeamBatch, radius: float, *, parallel_radius: float | None,
                   surface_photons: SurfacePhotonBatch | None = None,
                   surface_radius: float = 0.0, shadow_offset: float = 0.5) -> np.ndarray:
    """Radiance (N, 3) of pass `pass_index` that the pixel rays (eye, directions (N, 3),
    walked as `primary`) see through mirrors and dielectrics; its Fresnel choices and grid
    marching phase come from the pass's STREAM_CAMERA_PATHS stream."""
    rng = pass_rng(prepared.settings.seed, pass_index, STREAM_CAMERA_PATHS)
    offset = float(rng.random())
    levels = trace_paths(prepared, eye, directions, primary, primary_depth, rng,
                         march_offset=offset)
    return path_radiance(prepared, levels, len(directions), beams, radius,
                         parallel_radius=parallel_radius, surface_photons=surface_photons,
                         surface_radius=surface_radius, shadow_offset=shadow_offset)
