// test/hg_scalar_probe.glsl -- hg_phase from precomputed (cos, 1 - cos), one pair per texel.
//
// u_cos: RGBA32F, x = cos_theta, y = 1 - cos_theta. u_g: asymmetry.
// out_value = (hg_phase(x, y, u_g), 0, 0, 0).
#if defined VERTEX_SHADER
#include "test/fullscreen.glsl"
#endif

#if defined FRAGMENT_SHADER
#include "common/phase.glsl"

uniform sampler2D u_cos;
uniform float u_g;
out vec4 out_value;

void main() {
    vec4 c = texelFetch(u_cos, ivec2(gl_FragCoord.xy), 0);
    out_value = vec4(hg_phase(c.x, c.y, u_g), 0.0, 0.0, 0.0);
}
#endif
