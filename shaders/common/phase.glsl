// common/phase.glsl -- the Henyey-Greenstein phase function, evaluated without cancellation.
//
// Convention (docs/theory.md 1): cos_theta = dot(w_in, w_out), where w_in is the direction light
// travels before scattering and w_out the direction after, so g > 0 scatters forward (peak at
// cos_theta = 1). In the beam estimators the phase term is f(w_b, -w_c), so there
// cos_theta = -dot(w_b, w_c). The function is normalised over the sphere (integral = 1):
//
//   f(cos) = (1 - g^2) / (4 pi (1 + g^2 - 2 g cos)^(3/2))
//
// Why not write the denominator as it stands: 1 + g^2 - 2 g cos cancels in float32 near the
// peak (about 9 % error at g = 0.999, cos = 1 - 1e-7; docs/theory.md 6). The same quantity is
//   (1 - g)^2 + 2 g (1 - cos)   -- a sum of non-negative terms when g >= 0,
//   (1 + g)^2 - 2 g (1 + cos)   -- a sum of non-negative terms when g < 0,
// and 1 - cos (resp. 1 + cos) near the peak comes from the cross product, |a x b|^2 / (1 +- cos),
// which never rounds cos near +-1 (float32 spacing there is 6e-8).
//
//   one_minus_cos(a, b)      -> 1 - dot(a, b) for unit a, b; relative accuracy ~ float eps
//                               even when a ~ b. Range [0, 2].
//   one_plus_cos(a, b)       -> 1 + dot(a, b), the same way; accurate when a ~ -b.
//   hg_phase(cos_theta, one_minus_cos_theta, g)
//                            -> f in [1/sr]. g >= 0 uses one_minus_cos_theta (pass
//                               one_minus_cos(w_in, w_out)); g < 0 uses 1 + cos_theta, exact
//                               from cos_theta for cos_theta <= -0.5 (Sterbenz), so its backward
//                               peak is as accurate as cos_theta is: prefer hg_phase_dirs when
//                               g < 0 matters. |g| < HG_ISOTROPIC_G returns INV_4PI exactly.
//                               Returns 0 if the denominator is <= 0 (|g| >= 1). Expects
//                               |g| < 1 (the scene loader checks it).
//                               Debug: NaN if one_minus_cos_theta is outside [0, 2].
//   hg_phase_dirs(w_in, w_out, g)
//                            -> the same from two unit directions; accurate at both peaks.
//   hg_phase_cos_sin2(cos_theta, sin2_theta, g)
//                            -> the same as hg_phase_dirs from cos_theta = dot(w_in, w_out)
//                               and sin2_theta = |w_in x w_out|^2, for a caller that has both
//                               already (the beam pass): no second cross product, one branch.

#include "common/constants.glsl"
#include "common/math.glsl"

float one_minus_cos(vec3 a, vec3 b) {
    float c = dot(a, b);
    if (c > 0.0) {
        // 1 - c = (1 - c^2) / (1 + c) = |a x b|^2 / (1 + c) for unit vectors.
        vec3 n = cross(a, b);
        return dot(n, n) / (1.0 + c);
    }
    return 1.0 - c;
}

float one_plus_cos(vec3 a, vec3 b) {
    float c = dot(a, b);
    if (c < 0.0) {
        vec3 n = cross(a, b);
        return dot(n, n) / (1.0 - c);
    }
    return 1.0 + c;
}

// f from the denominator d = 1 + g^2 - 2 g cos, however it was formed.
float hg_phase_from_denom(float g, float d) {
    if (d <= 0.0) {
        return 0.0;
    }
    // (1 - g)(1 + g) rather than 1 - g^2: exact-ish when |g| -> 1.
    return INV_4PI * (1.0 - g) * (1.0 + g) / (d * sqrt(d));
}

float hg_phase(float cos_theta, float one_minus_cos_theta, float g) {
#ifdef BEAMVIZ_DEBUG
    if (!(one_minus_cos_theta >= 0.0 && one_minus_cos_theta <= 2.0)) {
        return debug_nan();
    }
#endif
    if (abs(g) < HG_ISOTROPIC_G) {
        return INV_4PI;
    }
    float d = g >= 0.0 ? sqr(1.0 - g) + 2.0 * g * one_minus_cos_theta
                       : sqr(1.0 + g) - 2.0 * g * (1.0 + cos_theta);
    return hg_phase_from_denom(g, d);
}

float hg_phase_dirs(vec3 w_in, vec3 w_out, float g) {
    if (abs(g) < HG_ISOTROPIC_G) {
        return INV_4PI;
    }
    float d = g >= 0.0 ? sqr(1.0 - g) + 2.0 * g * one_minus_cos(w_in, w_out)
                       : sqr(1.0 + g) - 2.0 * g * one_plus_cos(w_in, w_out);
    return hg_phase_from_denom(g, d);
}

float hg_phase_cos_sin2(float cos_theta, float sin2_theta, float g) {
    if (abs(g) < HG_ISOTROPIC_G) {
        return INV_4PI;
    }
    // 1 - cos (g >= 0) or 1 + cos (g < 0), each from sin^2 / (1 +- cos) on the side where cos
    // rounds (as one_minus_cos / one_plus_cos do).
    float s = g >= 0.0 ? 1.0 : -1.0;
    float c = s * cos_theta;
    float one_minus = c > 0.0 ? sin2_theta / (1.0 + c) : 1.0 - c;
    float d = sqr(1.0 - s * g) + 2.0 * abs(g) * one_minus;
    return hg_phase_from_denom(g, d);
}
