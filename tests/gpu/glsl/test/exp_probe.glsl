// test/exp_probe.glsl -- the exponential helpers, one case per texel.
//
// u_args: RGBA32F = (x, L, tau, dist).
// out_value = (expm1_neg_over(x, L), expm1_neg_over(vec3(x), L).g, exp_neg(tau),
//              transmittance(vec3(x), dist).b).
#if defined VERTEX_SHADER
#include "test/fullscreen.glsl"
#endif

#if defined FRAGMENT_SHADER
#include "common/math.glsl"
#include "common/transmittance.glsl"

uniform sampler2D u_args;
out vec4 out_value;

void main() {
    vec4 a = texelFetch(u_args, ivec2(gl_FragCoord.xy), 0);
    out_value = vec4(expm1_neg_over(a.x, a.y), expm1_neg_over(vec3(a.x), a.y).g,
                     exp_neg(a.z), transmittance(vec3(a.x), a.w).b);
}
#endif
