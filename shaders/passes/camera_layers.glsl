// passes/camera_layers.glsl -- per pixel, the crossings that passes/camera_media.glsl recorded,
// sorted by t up to the first visible surface s, become the layers common/camera_depth.glsl
// reads, as the CPU walk would make them: layer k = (t_k, tau(t_k)), layer 0 = (0, 0), the
// last one at s and repeated after it; and the scattering flag of each interval
// [t_k, t_(k+1)).
// With CAMERA_INTERVAL defined (one convex region of sigma_t in vacuum: gpu/medium_regions.py
// single_interval_sigma_t) it also writes each pixel's (s, t_in, t_out, 0): the interval of
// the ray before s where sigma_t is not zero (t_in = t_out = 0 where there is none), which is
// all the beam pass reads then.
// Defines: MAX_CROSSINGS, LAYERS (= MAX_CROSSINGS + 2), the bindings of camera_crossings.

#include "passes/camera_crossings.glsl"

#if defined COMPUTE_SHADER

layout(local_size_x = 8, local_size_y = 8) in;

uniform ivec2 u_film;                 // film size in pixels
uniform vec3 u_camera_sigma_t;        // sigma_t of the medium around the ray origin
uniform float u_camera_scatters;      // 1 if that medium scatters
uniform sampler2D u_surface_distance; // distance to the first visible surface (FAR: none)
layout(rgba32f, binding = 0) uniform writeonly image2DArray u_depth_layers;
layout(r32f, binding = 1) uniform writeonly image2DArray u_scatter_layers;
#ifdef CAMERA_INTERVAL
layout(rgba32f, binding = 2) uniform writeonly image2D u_camera_interval;
#endif

void main() {
    ivec2 texel = ivec2(gl_GlobalInvocationID.xy);
    if (texel.x >= u_film.x || texel.y >= u_film.y) {
        return;
    }
    uint pixel = uint(texel.y) * uint(u_film.x) + uint(texel.x);
    int n = int(min(counts[pixel], uint(MAX_CROSSINGS)));
    vec4 list[MAX_CROSSINGS];
    float scatter_list[MAX_CROSSINGS];
    for (int i = 0; i < n; ++i) {  // insertion sort by t (a handful of entries)
        uint index = pixel * uint(MAX_CROSSINGS) + uint(i);
        vec4 entry = entries[index];
        float scatter = scatter_changes[index];
        int j = i;
        while (j > 0 && list[j - 1].x > entry.x) {
            list[j] = list[j - 1];
            scatter_list[j] = scatter_list[j - 1];
            --j;
        }
        list[j] = entry;
        scatter_list[j] = scatter;
    }
    float s = texelFetch(u_surface_distance, texel, 0).r;
    vec3 sigma = u_camera_sigma_t;
    float scatters = u_camera_scatters;
    vec3 tau = vec3(0.0);
    float t_prev = 0.0;
    int layer = 0;
    imageStore(u_depth_layers, ivec3(texel, 0), vec4(0.0));
#ifdef CAMERA_INTERVAL
    bool inside = any(notEqual(sigma, vec3(0.0)));
    bool entered = inside;
    vec2 interval = vec2(0.0, inside ? s : 0.0);
#endif
    for (int i = 0; i < n && list[i].x < s; ++i) {
        imageStore(u_scatter_layers, ivec3(texel, layer), vec4(scatters > 0.5 ? 1.0 : 0.0));
        tau += sigma * (list[i].x - t_prev);
        t_prev = list[i].x;
        sigma += list[i].yzw;
        scatters += scatter_list[i];
        ++layer;
        imageStore(u_depth_layers, ivec3(texel, layer), vec4(t_prev, tau));
#ifdef CAMERA_INTERVAL
        bool now_inside = any(notEqual(sigma, vec3(0.0)));
        if (now_inside && !entered) {
            interval = vec2(t_prev, s);
            entered = true;
        } else if (inside && !now_inside) {
            interval.y = t_prev;
        }
        inside = now_inside;
#endif
    }
#ifdef CAMERA_INTERVAL
    imageStore(u_camera_interval, texel, vec4(s, interval, 0.0));
#endif
    imageStore(u_scatter_layers, ivec3(texel, layer), vec4(scatters > 0.5 ? 1.0 : 0.0));
    tau += sigma * (s - t_prev);
    ++layer;
    for (; layer < LAYERS; ++layer) {
        imageStore(u_depth_layers, ivec3(texel, layer), vec4(s, tau));
        imageStore(u_scatter_layers, ivec3(texel, layer), vec4(0.0));
    }
}

#endif
