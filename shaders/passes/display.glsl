// passes/display.glsl -- the running average, tonemapped into the window framebuffer.
//
// One full-screen triangle (no vertex buffer: corners from gl_VertexID) over the viewport the
// caller sets to the image's rectangle in the window. Per fragment:
//   x   = saturate(L * 2^u_exposure)              exposure in stops, clamp to [0, 1]
//   x   = x ^ (GAMMA_REF / u_gamma)               display gamma; u_gamma == GAMMA_REF is a no-op
//   out = sRGB OETF (x)                           as beamviz/output/png.py `tonemap`
// so at the default gamma the window shows the pixels `beamviz render --png` writes, and the
// overall curve is about x^(1 / u_gamma). A non-finite pixel is painted magenta: the renderer
// firewalls the average (STYLE.md rule 11), so one on screen is a bug to see, not to hide.
//
// Inputs:
//   u_image     RGBA32F texture, linear radiance [W m^-2 sr^-1], GL row order (bottom first)
//   u_exposure  stops (EV)                     u_gamma  display gamma (> 0)
// Defines: GAMMA_REF (float, from beamviz/viewer/controller.py DEFAULT_GAMMA).

#include "common/math.glsl"

#ifndef GAMMA_REF
#define GAMMA_REF 2.2
#endif

// sRGB transfer function (IEC 61966-2-1): linear segment below the breakpoint.
#define SRGB_BREAK 0.0031308

#if defined VERTEX_SHADER

out vec2 v_uv;

void main() {
    // Vertices 0, 1, 2 -> (0, 0), (2, 0), (0, 2): one triangle covering the viewport.
    vec2 corner = vec2((gl_VertexID << 1) & 2, gl_VertexID & 2);
    v_uv = corner;
    gl_Position = vec4(corner * 2.0 - 1.0, 0.0, 1.0);
}

#endif

#if defined FRAGMENT_SHADER

in vec2 v_uv;

uniform sampler2D u_image;
uniform float u_exposure;
uniform float u_gamma;

out vec4 out_color;

vec3 srgb_encode(vec3 x) {
    vec3 low = 12.92 * x;
    vec3 high = 1.055 * pow(x, vec3(1.0 / 2.4)) - 0.055;
    return mix(high, low, vec3(lessThanEqual(x, vec3(SRGB_BREAK))));
}

void main() {
    vec3 radiance = texture(u_image, v_uv).rgb;
    if (any(isnan(radiance)) || any(isinf(radiance))) {
        out_color = vec4(1.0, 0.0, 1.0, 1.0);
        return;
    }
    vec3 x = saturate(radiance * exp2(u_exposure));
    x = pow(x, vec3(GAMMA_REF / u_gamma));
    out_color = vec4(srgb_encode(x), 1.0);
}

#endif
