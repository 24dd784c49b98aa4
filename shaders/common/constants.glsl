// common/constants.glsl -- numeric constants and every epsilon the beamviz shaders use.
//
// No shader writes an epsilon inline (STYLE.md rule 5): each one lives here, next to what it
// guards. Each epsilon is an #ifndef-guarded default, so Python can override it by passing a
// define of the same name to ShaderLibrary (defines come before the file). Overrides must be
// float literals; ShaderLibrary formats Python floats that way.
//
// Constants (float):
//   PI, INV_PI = 1/pi, INV_2PI = 1/(2 pi), INV_4PI = 1/(4 pi)   (INV_4PI: isotropic phase)
//
// Epsilons (float, overridable):
//   PARALLEL_EPS         Beam x Beam 1D (theory.md 2.9 and 6): reject a camera-ray/beam pair
//                        when |w_c x w_b|^2 < PARALLEL_EPS, i.e. sin^2(theta) is so small that
//                        1/sin(theta) and the closest-point formulas (which divide by
//                        |w_c x w_b|^2) blow up. Default 1e-5 (SmallUPBP, gvpm); the energy
//                        lost is about that solid-angle fraction.
//   RADIUS_MIN           Smallest beam/kernel radius [world units]; a kernel ~ r^-D overflows
//                        float32 below it. Default 1e-7 (SmallUPBP).
//   HG_ISOTROPIC_G       |g| below which hg_phase returns INV_4PI exactly (common/phase.glsl).
//                        Default 1e-3 (SmallUPBP: the HG sampling formula divides by 2g, so
//                        evaluation switches at the same threshold to stay consistent).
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

#ifndef PARALLEL_EPS
#define PARALLEL_EPS 1e-5
#endif

#ifndef RADIUS_MIN
#define RADIUS_MIN 1e-7
#endif

#ifndef HG_ISOTROPIC_G
#define HG_ISOTROPIC_G 1e-3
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
