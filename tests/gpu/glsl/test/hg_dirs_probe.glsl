// test/hg_dirs_probe.glsl -- evaluates the HG helpers for pairs of directions, one per texel.
//
// u_w_in, u_w_out: RGBA32F, xyz = unit direction. u_g: asymmetry.
// out_value = (hg_phase(cos, one_minus_cos, g), hg_phase_dirs(w_in, w_out, g),
//              one_minus_cos(w_in, w_out), one_plus_cos(w_in, w_out)).
#if defined VERTEX_SHADER
#include "test/fullscreen.glsl"
#endif

#if defined FRAGMENT_SHADER
#include "common/phase.glsl"

uniform sampler2D u_w_in;
uniform sampler2D u_w_out;
uniform float u_g;
out vec4 out_value;

void main() {
    ivec2 texel = ivec2(gl_FragCoord.xy);
    vec3 w_in = texelFetch(u_w_in, texel, 0).xyz;
    vec3 w_out = texelFetch(u_w_out, texel, 0).xyz;
    float omc = one_minus_cos(w_in, w_out);
    out_value = vec4(hg_phase(dot(w_in, w_out), omc, u_g), hg_phase_dirs(w_in, w_out, u_g), omc,
                     one_plus_cos(w_in, w_out));
}
#endif
