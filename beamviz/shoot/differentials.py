"""Photon differentials (Igehy 1999; Schjøth et al. 2007; docs/theory.md §7): the footprint each
light path starts with. The kernels (shoot/kernels.py) carry it along the path and turn it
into the widths of the path's beams.

A path carries two position differentials dP_u, dP_v and two direction differentials dD_u,
dD_v, the derivatives of its ray with respect to the light's two sampling variables, as one
(N, 12) row [dP_u, dP_v, dD_u, dD_v]. They are scaled so that the paths a light emits in a
pass tile its emission domain (Δ = 1/√N per dimension): |dD_u × dD_v| is one path's share
Ω / (p_light N) of the solid angle Ω = 2π(1 - cos θ_max) of a point or spot light (the
light's position has no spread), and |dP_u × dP_v| one path's share A / (p_light N) of a
directional light's aperture area A (its direction has none).

A beam's footprint at v is the parallelogram of dP + v dD, whose cross-section ⟂ D has the
area a(v) = |D · ((dP_u + v dD_u) × (dP_v + v dD_v))|; its width is the radius of the disc
of that area, √(a(v)/π), clamped to [r_min, r_max]. The estimators take the kernel radius
linear between the widths at the beam's two ends (a cone frustum, exact for a beam leaving a
point light, where a(v) ∝ v²).
"""

from __future__ import annotations

import numpy as np

from beamviz.scene.prepare import LIGHT_DIRECTIONAL, LightTable
from beamviz.shoot.phase import orthonormal_basis

DIFFERENTIAL_COLUMNS = 12  # dP_u, dP_v, dD_u, dD_v


def emission_differentials(lights: LightTable, prob: np.ndarray, light: np.ndarray,
                           direction: np.ndarray) -> np.ndarray:
    """The differentials (N, 12) of N light path starts: `light` (N,) the index of each
    path's light, `direction` (N, 3) its unit direction, `prob` (L,) the lights' selection
    probabilities."""
    n = len(light)
    out = np.zeros((n, DIFFERENTIAL_COLUMNS))
    if n == 0:
        return out
    kind = lights.kind[light]
    collimated = kind == LIGHT_DIRECTIONAL
    domain = np.where(collimated, np.pi * lights.aperture_radius[light] ** 2,
                      2.0 * np.pi * (1.0 - lights.cos_max[light]))
    spacing = np.sqrt(domain / (prob[light] * n))
    t, s = orthonormal_basis(direction)  # t × s = direction, so the share is spacing²
    du, dv = spacing[:, None] * t, spacing[:, None] * s
    out[collimated, 0:3], out[collimated, 3:6] = du[collimated], dv[collimated]
    out[~collimated, 6:9], out[~collimated, 9:12] = du[~collimated], dv[~collimated]
    return out
