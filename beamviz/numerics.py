"""Numeric thresholds that the CPU code and the shaders must agree on, each defined once.

`GLSL_DEFINES` is written as ``#define``s before every program the shader library builds
(beamviz.gpu.shaders), and shaders/common/constants.glsl refuses to compile without them, so
no shader holds a copy of a value defined here. docs/numerics.md says what each one guards,
the bias it leaves and the test that covers it.
"""

from __future__ import annotations

import numpy as np

# Beam×Beam 1D: pairs with sin²θ = |ω_c × ω_b|² below this are evaluated with the finite
# Beam×Beam 2D form instead (estimators/bb1d.py): 1/sinθ and the closest-point formulas, which
# divide by sin²θ, blow up there, while the 2D form is bounded by the segment lengths.
PARALLEL_EPS = 1e-5
# Floor on every kernel radius: kernels ∝ r^-D overflow float32 below it (SmallUPBP's clamp).
RADIUS_MIN = 1e-7
# |g| below which Henyey–Greenstein is evaluated and sampled as isotropic (sampling divides
# by 2g; SmallUPBP switches evaluation at the same threshold).
ISOTROPIC_G = 1e-3
# Surface photons: a photon lights a query point only if their normals (each turned toward
# its own side: the photon's arrival side, the viewer's side) agree to within 60°, the same
# face of a surface, allowing for the facets of a tessellated curve.
NORMAL_COS_MIN = 0.5
# Gauss–Legendre rule along a near-parallel pair's chord in a grid medium, where the density
# varies along the beam: the symmetric 4-point nodes ±x_k on [-1, 1] and their weights.
CHORD_NODES, CHORD_WEIGHTS = np.polynomial.legendre.leggauss(4)

GLSL_DEFINES: dict[str, float] = {
    "PARALLEL_EPS": PARALLEL_EPS,
    "RADIUS_MIN": RADIUS_MIN,
    "HG_ISOTROPIC_G": ISOTROPIC_G,
    "NORMAL_COS_MIN": NORMAL_COS_MIN,
    "CHORD_NODE_INNER": float(CHORD_NODES[2]),
    "CHORD_NODE_OUTER": float(CHORD_NODES[3]),
    "CHORD_WEIGHT_INNER": float(CHORD_WEIGHTS[2]),
    "CHORD_WEIGHT_OUTER": float(CHORD_WEIGHTS[3]),
}
