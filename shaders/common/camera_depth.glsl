// common/camera_depth.glsl -- optical depth along this pass's pixel rays (fragment stages).
//
// The CPU traces every pixel ray through the medium boundaries it crosses and stores, per
// pixel, layer k of u_camera_depth = (t_k, optical depth rgb from the eye to t_k), for
// k < u_layers (beamviz/gpu/targets.py CameraTextures). Layer 0 is always the ray's origin,
// (0, 0), so it is never read (one texture fetch less per call: beam pass fragments make
// one call each, BENCHMARKS.md "Beam pass fragment cost"). Between boundaries the medium is
// homogeneous, so optical depth is linear in t: interpolate tau, never Tr (docs/theory.md 5.2).
//
//   camera_optical_depth(texel, t) -> optical depth (rgb, >= 0) from the eye to distance t
//                                     [m] along the ray of pixel `texel`; constant past the
//                                     last boundary.
//   camera_scatters(texel, t)      -> whether distance t [m] lies in an interval of that ray
//                                     that is in a scattering medium (layer k of
//                                     u_camera_scatters is 1 for t_k <= t < t_(k+1)); false
//                                     past the last boundary. The point-data estimate
//                                     counts photons only there, as the CPU's CameraLeg
//                                     does (sigma_s = 0 elsewhere; docs/theory.md 2.2).

//
// With GRID_MEDIA defined, the optical depth of the grid medium is added from this pass's
// deep shadow map (beamviz/hetero/dsm.py): u_grid_depth holds tau at slices k * far / S of
// rays through jittered points of each texel; it is read trilinearly (linear in tau).

uniform int u_layers;                   // boundaries stored per pixel
uniform sampler2DArray u_camera_depth;  // layer k: (t_k, optical depth rgb at t_k)
uniform sampler2DArray u_camera_scatters;  // layer k: 1 if interval [t_k, t_(k+1)) scatters

#ifdef GRID_MEDIA
uniform sampler3D u_grid_depth;  // (Wd, Hd, S + 1) optical depth, rows bottom-first
uniform float u_grid_far;        // distance of the last slice [m]
uniform vec2 u_grid_jitter;      // sample-ray offset in texels (x right, y down the image)

//   grid_optical_depth(image, t) -> tau of the grid medium at distance t [m] along the ray
//                                   through `image` (0..1 from the left and from the top).
float grid_optical_depth(vec2 image, float t) {
    ivec3 size = textureSize(u_grid_depth, 0);
    float u = image.x - u_grid_jitter.x / float(size.x);
    float v = 1.0 - image.y + u_grid_jitter.y / float(size.y);
    float slices = float(size.z - 1);
    float w = (clamp(t / u_grid_far, 0.0, 1.0) * slices + 0.5) / float(size.z);
    return u_grid_far > 0.0 ? texture(u_grid_depth, vec3(u, v, w)).r : 0.0;
}
#endif

// Optical depth along the pixel ray at distance t: linear between stored boundaries (exact
// for piecewise-homogeneous media, docs/theory.md 5.2's "interpolate tau, never Tr").
vec3 camera_optical_depth(ivec2 texel, float t) {
    vec4 prev = vec4(0.0);  // layer 0 is the ray's origin: t_0 = 0, tau = 0 (tracing.Walk)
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

// Interval k holds t when t_k <= t < t_(k+1): the first boundary beyond t closes it (the
// boundaries never decrease; t < 0 is the caller's to reject).
bool camera_scatters(ivec2 texel, float t) {
    for (int k = 1; k < u_layers; ++k) {
        if (t < texelFetch(u_camera_depth, ivec3(texel, k), 0).x) {
            return texelFetch(u_camera_scatters, ivec3(texel, k - 1), 0).r > 0.5;
        }
    }
    return false;
}
