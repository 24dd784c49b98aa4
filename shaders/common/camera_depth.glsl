// common/camera_depth.glsl -- optical depth along this pass's pixel rays (fragment stages).
//
// The CPU traces every pixel ray through the medium boundaries it crosses and stores, per
// pixel, layer k of u_camera_depth = (t_k, optical depth rgb from the eye to t_k), for
// k < u_layers (beamviz/gpu/targets.py CameraTextures). Between boundaries the medium is
// homogeneous, so optical depth is linear in t: interpolate tau, never Tr (theory.md 5.2).
//
//   camera_optical_depth(texel, t) -> optical depth (rgb, >= 0) from the eye to distance t
//                                     [m] along the ray of pixel `texel`; constant past the
//                                     last boundary.

uniform int u_layers;                   // boundaries stored per pixel
uniform sampler2DArray u_camera_depth;  // layer k: (t_k, optical depth rgb at t_k)

// Optical depth along the pixel ray at distance t: linear between stored boundaries (exact
// for piecewise-homogeneous media, theory.md 5.2's "interpolate tau, never Tr").
vec3 camera_optical_depth(ivec2 texel, float t) {
    vec4 prev = texelFetch(u_camera_depth, ivec3(texel, 0), 0);
    for (int k = 1; k < u_layers; ++k) {
        vec4 next = texelFetch(u_camera_depth, ivec3(texel, k), 0);
        if (t <= next.x) {
            float span = next.x - prev.x;
            float f = span > 0.0 ? (t - prev.x) / span : 0.0;
            return mix(prev.yzw, next.yzw, f);
        }
        prev = next;
    }
    return prev.yzw;
}

