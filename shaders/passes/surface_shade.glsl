// passes/surface_shade.glsl -- direct light leaving the visible diffuse surfaces toward the
// eye (deferred: one full-screen triangle over the visibility written by surfaces.glsl).
//
// The GPU twin of beamviz/estimators/surface_direct.py, followed term by term:
//   L = albedo / pi * sum_lights E V Tr_light,  times Tr_camera = exp(-tau_camera(t)),
//   E = I cos / d^2 (point; spot inside its cone, -to_light . axis >= cos_max), or
//   E = irradiance cos (directional, inside its aperture cylinder: along > 0, radial <= R),
// with cos taken against the shading normal turned toward the viewer (surfaces are
// two-sided; shading_normal below), a light counted only where it is on the viewer's side
// of the geometric normal too, every light term evaluated at the surface point pushed
// u_ray_epsilon off the geometric surface on the viewer's side (the CPU's shadow-ray
// origin), V from the shadow maps (shadow_lookup.glsl, its slope bias from the geometric
// cosine: the receiver's plane is the triangle's)
// and Tr_light analytic through the media regions (surface_media.glsl) over the shadow
// ray's length d - u_ray_epsilon. The surface point is w_c t: on the pixel ray, at the
// distance the visibility pass found, as the CPU's cam.position + direction * end_t.
// Mirror and dielectric surfaces get 0 (their light arrives with surface photons).
//
//   out_radiance  rgb: radiance [W/(m^2 sr)]; a: 1 where a surface is seen, else 0.
//
//
//   shading_normal(tri, p) -> the unit shading normal of triangle tri at eye-relative point
//       p, as beamviz/scene/geometry.py interpolate_normals: the corner normals mixed by
//       p's barycentric weights (clipped to the triangle), the corners' own normal where
//       all three agree (a flat triangle), the geometric normal where the mix is not on
//       its side. The weights come from the eye-relative corners in vertex_positions (the
//       visibility pass's vertex buffer, 9 floats a triangle).
//
// Defines: LIGHT_COUNT, REGION_COUNT (0 = no media), the bindings and units (see the
// includes), VERTEX_BINDING, KIND_DIFFUSE, LIGHT_POINT, LIGHT_SPOT, LIGHT_DIRECTIONAL.

#if defined VERTEX_SHADER

void main() {
    // One triangle that covers the whole viewport.
    vec2 corner = vec2(float((gl_VertexID & 1) << 2) - 1.0, float((gl_VertexID & 2) << 1) - 1.0);
    gl_Position = vec4(corner, 0.0, 1.0);
}

#elif defined FRAGMENT_SHADER

#include "common/constants.glsl"
#include "common/math.glsl"
#include "common/transmittance.glsl"
#include "common/camera_depth.glsl"
#include "passes/surface_common.glsl"
#include "passes/shadow_lookup.glsl"
#if REGION_COUNT > 0
#include "passes/surface_media.glsl"
#endif
#ifdef GRID_MEDIA
#include "passes/surface_grid.glsl"
#endif

layout(binding = DISTANCE_UNIT) uniform sampler2D u_distance;  // r: distance to the surface
layout(binding = TRIANGLE_UNIT) uniform sampler2D u_triangle;  // r: its triangle index
uniform float u_triangle_count;  // triangles uploaded; u_triangle >= this: no surface
uniform float u_ray_epsilon;     // the scene's ray offset off surfaces [m]

layout(std430, binding = VERTEX_BINDING) readonly buffer VertexBlock {
    float vertex_positions[];  // eye-relative corners, (x, y, z) x 3 per triangle [m]
};

out vec4 out_radiance;

vec3 triangle_corner(int tri, int k) {
    int base = 9 * tri + 3 * k;
    return vec3(vertex_positions[base], vertex_positions[base + 1], vertex_positions[base + 2]);
}

vec3 shading_normal(int tri, vec3 p) {
    TriangleRecord record = triangles[tri];
    vec3 mixed;
    if (record.normal_a == record.normal_b && record.normal_a == record.normal_c) {
        mixed = record.normal_a;
    } else {
        vec3 a = triangle_corner(tri, 0);
        vec3 e1 = triangle_corner(tri, 1) - a;
        vec3 e2 = triangle_corner(tri, 2) - a;
        vec3 v = p - a;
        float d00 = dot(e1, e1);
        float d01 = dot(e1, e2);
        float d11 = dot(e2, e2);
        float d20 = dot(v, e1);
        float d21 = dot(v, e2);
        float denom = d00 * d11 - d01 * d01;
        float w1 = max(safe_div(d11 * d20 - d01 * d21, denom), 0.0);
        float w2 = max(safe_div(d00 * d21 - d01 * d20, denom), 0.0);
        float w0 = max(1.0 - w1 - w2, 0.0);
        mixed = normalize(w0 * record.normal_a + w1 * record.normal_b + w2 * record.normal_c);
    }
    return dot(mixed, record.normal) > 0.0 ? mixed : record.normal;
}

void main() {
    ivec2 texel = ivec2(gl_FragCoord.xy);
    float triangle = texelFetch(u_triangle, texel, 0).r;
    if (!(triangle < u_triangle_count)) {
        out_radiance = vec4(0.0);
        return;
    }
    TriangleRecord record = triangles[int(triangle)];
    if (record.kind != KIND_DIFFUSE) {
        out_radiance = vec4(0.0, 0.0, 0.0, 1.0);
        return;
    }
    float t = texelFetch(u_distance, texel, 0).r;
    vec3 w_c = surface_pixel_ray(gl_FragCoord.xy);
    bool front = dot(record.normal, w_c) < 0.0;
    vec3 n_f = front ? record.normal : -record.normal;
    vec3 n_s = shading_normal(int(triangle), w_c * t);
    vec3 ns_f = front ? n_s : -n_s;  // on n_f's side, as shading_normal keeps it
    vec3 origin = w_c * t + n_f * u_ray_epsilon;

    vec3 irradiance = vec3(0.0);
    for (int i = 0; i < LIGHT_COUNT; ++i) {
        vec3 to_light;
        float dist;
        float falloff;
        bool inside;
        if (lights[i].kind == LIGHT_DIRECTIONAL) {
            to_light = -lights[i].direction;
            vec3 rel = origin - lights[i].position;
            float along = dot(rel, lights[i].direction);
            vec3 radial = rel - along * lights[i].direction;
            inside = along > 0.0 && dot(radial, radial) <= sqr(lights[i].aperture_radius);
            dist = max(along, 0.0);
            falloff = 1.0;
        } else {
            vec3 delta = lights[i].position - origin;
            dist = length(delta);
            inside = dist > 0.0;
            to_light = inside ? delta / dist : vec3(0.0);
            if (lights[i].kind == LIGHT_SPOT) {
                inside = inside && dot(-to_light, lights[i].direction) >= lights[i].cos_max;
            }
            falloff = inside ? 1.0 / (dist * dist) : 0.0;
        }
        float cos_geometric = dot(n_f, to_light);
        float cos_theta = dot(ns_f, to_light);
        if (!(inside && cos_geometric > 0.0 && cos_theta > 0.0)) {
            continue;
        }
        if (!shadow_visible(i, origin, dist, cos_geometric)) {
            continue;
        }
#if REGION_COUNT > 0
        vec3 tau = segment_optical_depth(origin, to_light, dist - u_ray_epsilon);
#else
        vec3 tau = vec3(0.0);
#endif
#ifdef GRID_MEDIA
        tau += vec3(light_grid_depth(i, origin, lights[i].position));
#endif
        irradiance += lights[i].intensity * (cos_theta * falloff) * exp_neg(tau);
    }
    vec3 camera_tau = camera_optical_depth(texel, t);
#ifdef GRID_MEDIA
    vec2 image = vec2(gl_FragCoord.x + u_jitter.x, u_size.y - gl_FragCoord.y + u_jitter.y)
                 / u_size;
    camera_tau += vec3(grid_optical_depth(image, t));
#endif
    vec3 radiance = record.albedo * INV_PI * irradiance * exp_neg(camera_tau);
#ifndef BEAMVIZ_DEBUG
    if (any(isnan(radiance)) || any(isinf(radiance))) {
        radiance = vec3(0.0);  // firewall: a non-finite pixel never reaches the estimate
    }
#endif
    out_radiance = vec4(radiance, 1.0);
}

#endif
