// passes/camera_media.glsl -- the medium boundaries along this pass's pixel rays, on the GPU
// (beamviz/gpu/passes/camera_media.py), instead of a CPU walk of every pixel ray.
//
// Draw 1 (vertex + fragment): every invisible medium-boundary triangle is rasterized with the
// pass's camera (eye-relative, the jittered projection the other passes use); each fragment
// is a crossing of its pixel ray, at t = (n . p) / (n . w) along the ray w = pixel_ray().
// Crossing into the triangle's back side changes sigma_t by (back - front) and the
// scattering flag by (scatters(back) - scatters(front)); out of it, by the opposite. Each
// fragment appends (t, the change) to its pixel's list (an atomic counter per pixel); the
// order does not matter, since the optical depth is the sum of the changes' ramps:
//   tau(t) = sigma_camera t + sum_i delta_i max(t - t_i, 0).
// Then passes/camera_layers.glsl (compute): per pixel, the list sorted by t up to the first visible
// surface s gives the layers common/camera_depth.glsl reads, as the CPU walk would: layer k
// = (t_k, tau(t_k)), layer 0 = (0, 0), the last one at s and repeated after it, and the
// scattering flag of each interval [t_k, t_(k+1)).
//
// Defines: MAX_CROSSINGS (entries kept per pixel; the CPU walk's MAX_CROSSINGS), the SSBO
// bindings of passes/camera_crossings.glsl, POSITION_LOCATION, NORMAL_LOCATION,
// SIGMA_LOCATION, SCATTER_LOCATION (see beamviz/gpu/passes/camera_media.py).

#include "passes/camera_crossings.glsl"


#if defined VERTEX_SHADER

layout(location = POSITION_LOCATION) in vec3 in_position;      // eye-relative [m]
layout(location = NORMAL_LOCATION) in vec3 in_normal;          // the triangle's front side
layout(location = SIGMA_LOCATION) in vec3 in_sigma_change;     // sigma_t(back) - sigma_t(front)
layout(location = SCATTER_LOCATION) in float in_scatter_change;

uniform mat4 u_camera_to_clip;

flat out vec3 v_point;
flat out vec3 v_normal;
flat out vec3 v_sigma_change;
flat out float v_scatter_change;

void main() {
    v_point = in_position;
    v_normal = in_normal;
    v_sigma_change = in_sigma_change;
    v_scatter_change = in_scatter_change;
    vec4 clip = u_camera_to_clip * vec4(in_position, 1.0);
    // z = 0: only the eye plane clips (as passes/beams.glsl), so crossings nearer than the
    // near plane are kept too.
    gl_Position = vec4(clip.xy, 0.0, clip.w);
}

#elif defined FRAGMENT_SHADER

#include "common/camera_ray.glsl"

flat in vec3 v_point;
flat in vec3 v_normal;
flat in vec3 v_sigma_change;
flat in float v_scatter_change;

void main() {
    vec3 w = pixel_ray(gl_FragCoord.xy);
    float facing = dot(v_normal, w);
    if (facing == 0.0) {
        return;  // the ray runs inside the triangle's plane: no crossing
    }
    float t = dot(v_normal, v_point) / facing;
    if (!(t > 0.0)) {
        return;
    }
    ivec2 texel = ivec2(gl_FragCoord.xy);
    uint pixel = uint(texel.y) * uint(u_size.x) + uint(texel.x);
    uint slot = atomicAdd(counts[pixel], 1u);
    if (slot < uint(MAX_CROSSINGS)) {
        float into_back = facing < 0.0 ? 1.0 : -1.0;
        uint index = pixel * uint(MAX_CROSSINGS) + slot;
        entries[index] = vec4(t, into_back * v_sigma_change);
        scatter_changes[index] = into_back * v_scatter_change;
    }
}

#endif
