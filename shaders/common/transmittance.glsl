// common/transmittance.glsl -- transmittance in homogeneous media, Tr = exp(-sigma_t d).
//
// Heterogeneous media (ray-marched optical depth, deep shadow maps) are not handled here.
//
//   exp_neg(tau)                 -> exp(-tau) per channel (float or vec3). tau: optical depth
//                                   >= 0 (dimensionless). Returns exact 0 for
//                                   tau > EXP_NEG_TAU_MAX, +inf included, never a denormal.
//                                   A NaN tau stays NaN: it is an upstream bug, and the NaN
//                                   firewall / debug resolve must see it.
//                                   Debug: NaN if tau < 0.
//   transmittance(sigma_t, dist) -> exp(-sigma_t dist) per channel. sigma_t: extinction
//                                   [1/length] >= 0 (vec3, RGB); dist: length >= 0, may be +inf.
//                                   A channel with sigma_t == 0 gives exactly 1 (vacuum), even
//                                   for dist = +inf where sigma_t * dist would be NaN.

#include "common/constants.glsl"
#include "common/math.glsl"

vec3 exp_neg(vec3 tau) {
#ifdef BEAMVIZ_DEBUG
    if (any(lessThan(tau, vec3(0.0)))) {
        return vec3(debug_nan());
    }
#endif
    // mix with a bvec selects (no arithmetic), so exp(-inf) or a flushed denormal cannot leak.
    return mix(exp(-tau), vec3(0.0), greaterThan(tau, vec3(EXP_NEG_TAU_MAX)));
}

float exp_neg(float tau) {
    return exp_neg(vec3(tau)).x;
}

vec3 transmittance(vec3 sigma_t, float dist) {
    vec3 tau = mix(sigma_t * dist, vec3(0.0), equal(sigma_t, vec3(0.0)));
    return exp_neg(tau);
}
