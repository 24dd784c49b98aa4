// common/math.glsl -- small guarded math helpers shared by every pass.
//
// Inputs and outputs are float32. "Guarded" means each helper is defined for the inputs that
// rounding produces from valid math (a slightly negative 1 - cos^2, a zero divisor) and says
// what it returns there. With BEAMVIZ_DEBUG defined, a helper whose input is wrong by more
// than rounding returns NaN instead of clamping, so the debug resolve paints the pixel
// magenta (STYLE.md rule 11: debug assertions rather than silent clamps).
//
//   debug_nan()              -> a quiet NaN (for BEAMVIZ_DEBUG assertions)
//   sqr(x)                   -> x * x                                    (float, vec3)
//   saturate(x)              -> clamp(x, 0, 1)                           (float, vec3)
//   safe_sqrt(x)             -> sqrt(max(x, 0)); x is >= 0 up to rounding (r^2 - d^2,
//                               1 - cos^2). Debug: NaN if x < -SAFE_SQRT_DEBUG_TOL or x is NaN.
//   safe_div(a, b)           -> a / b, or 0 when b == 0 ("pdf > 0 ? w / pdf : 0", as mitsuba
//                               guards it)                               (float; vec3 / float)
//   expm1_neg_over(x, L)     -> (1 - exp(-x L)) / x = integral of exp(-x t) dt over t in [0, L]
//                               (float or vec3 x). x: a rate [1/length] (sigma_t, or kappa of
//                               docs/theory.md 2.7), any sign; L: a finite length >= 0. Result in
//                               [length]; tends to L as x -> 0 (exactly L at x = 0).
//   orthonormal_basis(n, e1, e2)
//                            -> out e1, e2: unit vectors with (e1, e2, n) orthonormal, for a
//                               unit n; continuous except across n.z = 0 and branch-free in
//                               the vector maths (Duff et al. 2017, "Building an Orthonormal
//                               Basis, Revisited").
//   box_interval(o, d, lo, hi, t0, t1)
//                            -> [t0, t1] clipped to the box lo <= o + t d <= hi on every axis
//                               (Kay-Kajiya slabs): vec2(t_in, t_out), empty (x > y) where
//                               the ray misses the box in that range.

#include "common/constants.glsl"

float debug_nan() {
    return uintBitsToFloat(0x7fc00000u);
}

float sqr(float x) {
    return x * x;
}

vec3 sqr(vec3 x) {
    return x * x;
}

float saturate(float x) {
    return clamp(x, 0.0, 1.0);
}

vec3 saturate(vec3 x) {
    return clamp(x, vec3(0.0), vec3(1.0));
}

float safe_sqrt(float x) {
#ifdef BEAMVIZ_DEBUG
    // Written so that NaN fails the test too.
    if (!(x >= -SAFE_SQRT_DEBUG_TOL)) {
        return debug_nan();
    }
#endif
    return sqrt(max(x, 0.0));
}

float safe_div(float a, float b) {
    return b != 0.0 ? a / b : 0.0;
}

vec3 safe_div(vec3 a, float b) {
    return b != 0.0 ? a / b : vec3(0.0);
}

float expm1_neg_over(float x, float L) {
    float y = x * L;
    // 1 - exp(-y) cancels as y -> 0 (docs/theory.md 6, "sigma_t -> 0"): float32 keeps about
    // 6e-8 / y of it, 6e-4 relative at y = 1e-4. Below EXPM1_SERIES_MAX use the Taylor series
    // L (1 - y/2 + y^2/6 - y^3/24 + y^4/120); its first two terms are the docs/theory.md form,
    // the rest let the switch sit at y = 0.1 with truncation error y^5/720 < 1.4e-8.
    if (abs(y) < EXPM1_SERIES_MAX) {
        return L * (1.0 - y * (0.5 - y * (1.0 / 6.0 - y * (1.0 / 24.0 - y * (1.0 / 120.0)))));
    }
    return (1.0 - exp(-y)) / x;
}

vec3 expm1_neg_over(vec3 x, float L) {
    return vec3(expm1_neg_over(x.r, L), expm1_neg_over(x.g, L), expm1_neg_over(x.b, L));
}

void orthonormal_basis(vec3 n, out vec3 e1, out vec3 e2) {
    float sgn = n.z >= 0.0 ? 1.0 : -1.0;
    float a = -1.0 / (sgn + n.z);
    float b = n.x * n.y * a;
    e1 = vec3(1.0 + sgn * n.x * n.x * a, sgn * b, -sgn * n.x);
    e2 = vec3(b, sgn + n.y * n.y * a, -n.y);
}

vec2 box_interval(vec3 o, vec3 d, vec3 lo, vec3 hi, float t0, float t1) {
    for (int k = 0; k < 3; ++k) {
        if (d[k] == 0.0) {
            if (o[k] < lo[k] || o[k] > hi[k]) {
                return vec2(1.0, 0.0);  // parallel to this slab and outside it
            }
            continue;
        }
        float a = (lo[k] - o[k]) / d[k];
        float b = (hi[k] - o[k]) / d[k];
        t0 = max(t0, min(a, b));
        t1 = min(t1, max(a, b));
    }
    return vec2(t0, t1);
}
