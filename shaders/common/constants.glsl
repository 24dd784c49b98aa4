// common/constants.glsl -- numeric constants and every epsilon the beamviz shaders use.
//
// No shader writes an epsilon inline (STYLE.md rule 5): each one lives here, next to what it
// guards. The values the CPU code shares come from Python; each GLSL-only epsilon is an
// #ifndef-guarded default, so Python can override it by passing a define of the same name to
// ShaderLibrary (defines come before the file). Overrides must be float literals;
// ShaderLibrary formats Python floats that way.
//
// Constants (float):
//   PI, INV_PI = 1/pi, INV_2PI = 1/(2 pi), INV_4PI = 1/(4 pi)   (INV_4PI: isotropic phase)
//
// Shared with the CPU code (float; defined once in beamviz/numerics.py, which the shader
// library writes as defines before every program; compiling without them is an error):
//   PARALLEL_EPS         Beam x Beam 1D (docs/theory.md 2.9 and 6): a camera-ray/beam pair with
//                        |w_c x w_b|^2 < PARALLEL_EPS is evaluated with the finite Beam x Beam
//                        2D form (passes/beams.glsl near_parallel_radiance), because 1/sin and
//                        the closest-point formulas, which divide by |w_c x w_b|^2, blow up.
//   RADIUS_MIN           Smallest beam/kernel radius [world units]; a kernel ~ r^-D overflows
//                        float32 below it.
//   HG_ISOTROPIC_G       |g| below which hg_phase returns INV_4PI exactly (common/phase.glsl);
//                        the HG sampling formula divides by 2g, so evaluation switches at the
//                        same threshold as the CPU sampler.
//   CHORD_NODE_INNER, CHORD_NODE_OUTER, CHORD_WEIGHT_INNER, CHORD_WEIGHT_OUTER
//                        the symmetric 4-point Gauss-Legendre rule on [-1, 1] (nodes +-x,
//                        weights w) along a near-parallel pair's chord in a grid medium.
//
// Epsilons (float, GLSL only, overridable):
//   EXPM1_SERIES_MAX     |x L| below which expm1_neg_over (common/math.glsl) uses its Taylor
//                        series instead of (1 - exp(-x L)) / x. Default 0.1: there the direct
//                        form loses about 6e-7 relative to cancellation and the five-term
//                        series about 1e-8 to truncation.
//   EXP_NEG_TAU_MAX      Optical depth above which exp_neg (common/transmittance.glsl) returns
//                        exact 0. Default 87.0: exp(-87.34) is the smallest normal float32,
//                        beyond it drivers differ (denormal or flushed to zero).
//   SAFE_SQRT_DEBUG_TOL  Only with BEAMVIZ_DEBUG: safe_sqrt(x) returns NaN (painted magenta by
//                        the debug resolve) when x < -SAFE_SQRT_DEBUG_TOL, i.e. when the
//                        argument is negative by more than rounding. Default 1e-4.

const float PI = 3.14159265358979323846;
const float INV_PI = 0.31830988618379067154;
const float INV_2PI = 0.15915494309189533577;
const float INV_4PI = 0.07957747154594766788;

#if !defined PARALLEL_EPS || !defined RADIUS_MIN || !defined HG_ISOTROPIC_G
#error "shared constants missing: build programs with beamviz.gpu.shaders.ShaderLibrary"
#endif
#if !defined CHORD_NODE_INNER || !defined CHORD_NODE_OUTER || !defined CHORD_WEIGHT_INNER
#error "shared constants missing: build programs with beamviz.gpu.shaders.ShaderLibrary"
#endif
#if !defined CHORD_WEIGHT_OUTER
#error "shared constants missing: build programs with beamviz.gpu.shaders.ShaderLibrary"
#endif

#ifndef EXPM1_SERIES_MAX
#define EXPM1_SERIES_MAX 0.1
#endif

#ifndef EXP_NEG_TAU_MAX
#define EXP_NEG_TAU_MAX 87.0
#endif

#ifndef SAFE_SQRT_DEBUG_TOL
#define SAFE_SQRT_DEBUG_TOL 1e-4
#endif
