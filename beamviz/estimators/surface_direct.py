"""Direct light on diffuse surfaces seen by the camera (the CPU reference of the surface pass).

L = (albedo/π) Σ_lights E_light(x) V(x) Tr(light→x), then × Tr(eye→x) by the caller, with
E = I cos/d² for point and spot lights (I = Φ/4π or Φ/(2π(1-cos θ_max)) inside the cone) and
E = irradiance·cos for a directional light inside its aperture cylinder. Indirect surface
light is not part of this estimate (it arrives with surface photons).

The cosine is the shading normal's (the interpolated corner normals, as pbrt and Mitsuba
evaluate a BSDF); the geometric normal decides the side: a light behind the surface, or
below its shading hemisphere, gives nothing, and the shadow ray starts off the geometric
surface on the viewer's side (docs/estimators.md, "Shading normals").
"""

from __future__ import annotations

import numpy as np

from beamviz.raycast import MISS
from beamviz.scene.prepare import DIFFUSE, LIGHT_DIRECTIONAL, PreparedScene
from beamviz.shoot.media import exp_neg
from beamviz.shoot.tracking import march_optical_depth, march_step
from beamviz.tracing import walk


def direct_radiance(prepared: PreparedScene, hit_point: np.ndarray, hit_triangle: np.ndarray,
                    view_dir: np.ndarray, *, march_offset: float = 0.5) -> np.ndarray:
    """Outgoing radiance (N, 3) towards the camera at camera-ray hits.

    hit_point : (N, 3); hit_triangle : (N,) (MISS for none); view_dir : (N, 3) camera ray
    directions (towards the surface).
    march_offset : phase in [0, 1) of a step of the shadow rays' march through grid media.
        A fixed phase is a quadrature bias that no number of passes removes; the progressive
        renderer draws it per pass (STREAM_SHADOW_RAYS), so the average is unbiased in τ.
    """
    n = len(hit_point)
    out = np.zeros((n, 3))
    hit = hit_triangle != MISS
    surf = np.where(hit, prepared.triangle_surface[np.where(hit, hit_triangle, 0)], 0)
    diffuse = hit & (prepared.surfaces.kind[surf] == DIFFUSE)
    idx = np.flatnonzero(diffuse)
    if len(idx) == 0:
        return out
    tri = hit_triangle[idx]
    normal = prepared.triangle_normal[tri]
    front = np.einsum("nc,nc->n", normal, view_dir[idx]) < 0
    n_f = np.where(front[:, None], normal, -normal)
    shading = prepared.shading_normal(tri, hit_point[idx])
    ns_f = np.where(front[:, None], shading, -shading)  # same side as n_f (interpolate_normals)
    s = prepared.triangle_surface[tri]
    side_medium = np.where(front, prepared.surfaces.front_medium[s],
                           prepared.surfaces.back_medium[s])
    origin = hit_point[idx] + n_f * prepared.ray_epsilon
    lights = prepared.lights
    irradiance = np.zeros((len(idx), 3))
    for li in range(lights.count):
        if lights.kind[li] == LIGHT_DIRECTIONAL:
            to_light = np.broadcast_to(-lights.direction[li], origin.shape)
            along = (origin - lights.position[li]) @ lights.direction[li]
            radial = origin - lights.position[li] - along[:, None] * lights.direction[li]
            inside = (along > 0) & (np.einsum("nc,nc->n", radial, radial)
                                    <= lights.aperture_radius[li] ** 2)
            dist = np.maximum(along, 0.0)
            falloff = np.ones(len(idx))
            intensity = lights.intensity[li]
        else:
            delta = lights.position[li] - origin
            dist = np.linalg.norm(delta, axis=1)
            to_light = delta / np.maximum(dist, 1e-300)[:, None]
            inside = dist > 0
            if lights.cos_max[li] > -1.0:
                inside &= (-to_light @ lights.direction[li]) >= lights.cos_max[li]
            falloff = 1.0 / np.maximum(dist, 1e-300) ** 2
            intensity = lights.intensity[li]
        cos = np.einsum("nc,nc->n", ns_f, to_light)
        lit = inside & (cos > 0) & (np.einsum("nc,nc->n", n_f, to_light) > 0)
        if not lit.any():
            continue
        k = np.flatnonzero(lit)
        shadow = walk(prepared, origin[k], np.ascontiguousarray(to_light[k]), side_medium[k],
                      tmax=dist[k] - prepared.ray_epsilon)
        visible = shadow.end_triangle == MISS
        tau = shadow.optical_depth(prepared.media.sigma_t_uniform, shadow.end_t)
        if prepared.media.heterogeneous.any():
            tau += march_optical_depth(prepared.media, origin[k], to_light[k],
                                       np.zeros(len(k)), shadow.end_t,
                                       step=march_step(prepared.media),
                                       offset=march_offset)[:, None]
        with np.errstate(under="ignore"):  # light lost in thick media flushes to zero
            contrib = (intensity[None, :] * (cos[k] * falloff[k])[:, None] * exp_neg(tau)
                       * visible[:, None])
        irradiance[k] += contrib
    out[idx] = prepared.surfaces.albedo[s] / np.pi * irradiance
    return out
