// passes/surfaces.glsl -- visibility of the scene's surfaces from the eye (the G-buffer of
// the surface pass, beamviz/gpu/passes/surfaces.py).
//
// Draws every non-NULL triangle (NULL surfaces are invisible medium boundaries) with a depth
// test, two-sided, and writes per pixel
//   out_distance  distance [m] along the pixel ray from the eye to the nearest surface
//                 (cleared to beamviz.tracing.FAR where none)
//   out_triangle  index of that triangle in the uploaded list, as a float (exact below 2^24;
//                 cleared to FAR where none)
//
// Positions are relative to the eye (made in float64 on the CPU, then float32), so the eye
// is the origin. The distance is the exact ray-plane distance of the pixel ray:
//   t = dot(n, p) / dot(n, w_c),
// p the interpolated eye-relative position (any point of the triangle's plane does) and w_c
// the pixel ray rebuilt like the CPU's, so w_c t lies on the pixel ray whatever point of the
// plane the rasterizer interpolated. llvmpipe interpolates from the unsnapped float vertices
// and there length(p) agrees with t to 7e-7; a rasterizer that interpolates from vertices
// snapped to its sub-pixel grid (1/256 pixel) puts p beside the ray, which at a grazing view
// (tan of the incidence ~ 4) moves length(p) by an estimated ~1e-4 relative but not t.
// The depth test compares t / u_depth_range written to gl_FragDepth: linear, so 24-bit depth
// resolves 6e-8 of the scene's depth range, where the projective depth with the renderer's
// near plane (1e-4 of the scene) would resolve only millimetres.
//
// Inputs: in_position (location POSITION_LOCATION): vertex minus eye [m].
// Uniforms: u_camera_to_clip (projection x rotation, eye-relative), u_depth_range [m].
// Defines: POSITION_LOCATION, TRIANGLE_BINDING, KIND_DIFFUSE (see surface_common.glsl).

#if defined VERTEX_SHADER

layout(location = POSITION_LOCATION) in vec3 in_position;

uniform mat4 u_camera_to_clip;

out vec3 v_position;

void main() {
    v_position = in_position;
    gl_Position = u_camera_to_clip * vec4(in_position, 1.0);
}

#elif defined FRAGMENT_SHADER

#include "passes/surface_common.glsl"

uniform float u_depth_range;  // every surface lies closer than this to the eye [m]

in vec3 v_position;

layout(location = 0) out float out_distance;
layout(location = 1) out float out_triangle;

void main() {
    vec3 w_c = surface_pixel_ray(gl_FragCoord.xy);
    vec3 n = triangles[gl_PrimitiveID].normal;
    float denom = dot(n, w_c);
    float t = abs(denom) > PLANE_GRAZING_EPS ? dot(n, v_position) / denom : length(v_position);
    out_distance = t;
    out_triangle = float(gl_PrimitiveID);
    gl_FragDepth = clamp(t / u_depth_range, 0.0, 1.0);
}

#endif
