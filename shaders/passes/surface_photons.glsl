// passes/surface_photons.glsl -- surface photons splatted onto the visible diffuse surfaces
// with a 2D disc kernel (the GPU twin of beamviz/estimators/surface_photons.py).
//
// One instance per photon, four vertices (a triangle strip). Positions are relative to the
// eye (float64-made on the CPU), so the eye is the origin. The quad is only a coverage proxy:
// it faces the photon from the eye and has the conservative half-width
// w = r D / sqrt(D^2 - r^2) (D = eye-to-photon distance: the cross-section of the cone
// tangent to the ball of radius r) plus a guard band, so every pixel whose visible surface
// point lies within r of the photon gets a fragment; the eye inside 1.01 r of the photon
// makes it a full-screen quad. Each fragment then rebuilds its surface point from the
// visibility pass (distance and triangle index textures of passes/surfaces.glsl) and
// evaluates, as the CPU does,
//   L = albedo / pi * K_r(|x - x_i|) * Phi_i * exp(-tau_camera(t))
// for a diffuse triangle, |x - x_i| < r, and dot(n_view, n_i) > NORMAL_COS_MIN (n_view: the
// triangle's normal turned toward the viewer; n_i: the photon's, turned toward its arrival).
// K_r: box 1/(pi r^2), or with KERNEL_EPANECHNIKOV 2/(pi r^2) (1 - d^2/r^2).
//
// Inputs (per instance; beamviz/gpu/passes/surface_photons.py SURFACE_PHOTON_INSTANCE_DTYPE):
//   in_position  photon minus eye [m]   in_normal  unit facing normal   in_flux  Phi [W]
// Defines: NORMAL_COS_MIN, KERNEL_EPANECHNIKOV (else box), GRID_MEDIA (camera leg through a
// grid medium from this pass's deep shadow map), and those of passes/surface_common.glsl.

// Guard band around the quad, in pixels at the photon's distance: the rasterizer snaps
// vertices to a sub-pixel grid (as passes/beams.glsl); coverage is decided per fragment.
#define GUARD_PIXELS 1.0
// Eye closer to the photon than this many radii: no quad covers the ball, so full screen.
#define EYE_INSIDE_FACTOR 1.01

#if defined VERTEX_SHADER

layout(location = IN_POSITION_LOCATION) in vec3 in_position;
layout(location = IN_NORMAL_LOCATION) in vec3 in_normal;
layout(location = IN_FLUX_LOCATION) in vec3 in_flux;

uniform mat4 u_camera_to_clip;  // projection x rotation, for eye-relative positions
uniform float u_radius;
uniform float u_pixel_angle;    // pixel footprint per metre of distance: 2 tan(fov/2) / height

flat out vec3 v_position;
flat out vec3 v_normal;
flat out vec3 v_flux;

void main() {
    v_position = in_position;
    v_normal = in_normal;
    v_flux = in_flux;

    int corner = gl_VertexID & 3;
    vec2 side = vec2((corner & 1) == 0 ? -1.0 : 1.0, (corner & 2) == 0 ? -1.0 : 1.0);
    float dist = length(in_position);
    if (dist <= u_radius * EYE_INSIDE_FACTOR) {
        gl_Position = vec4(side, 0.0, 1.0);
        return;
    }
    vec3 axis = in_position / dist;
    vec3 helper = abs(axis.x) < 0.9 ? vec3(1.0, 0.0, 0.0) : vec3(0.0, 1.0, 0.0);
    vec3 e1 = normalize(cross(axis, helper));
    vec3 e2 = cross(axis, e1);
    float half_width = u_radius * dist / sqrt(dist * dist - u_radius * u_radius);
    // A pixel spans at most u_pixel_angle * dist metres in the quad's plane (less off-axis).
    half_width += GUARD_PIXELS * u_pixel_angle * dist;
    vec3 p = in_position + half_width * (side.x * e1 + side.y * e2);
    vec4 clip = u_camera_to_clip * vec4(p, 1.0);
    // z = 0 keeps every vertex inside the depth range (as passes/beams.glsl).
    gl_Position = vec4(clip.xy, 0.0, clip.w);
}

#elif defined FRAGMENT_SHADER

#include "common/constants.glsl"
#include "common/math.glsl"
#include "common/transmittance.glsl"
#include "common/camera_depth.glsl"
#include "passes/surface_common.glsl"

uniform float u_radius;
layout(binding = DISTANCE_UNIT) uniform sampler2D u_distance;  // r: distance to the surface
layout(binding = TRIANGLE_UNIT) uniform sampler2D u_triangle;  // r: its triangle index
uniform float u_triangle_count;  // triangles uploaded; u_triangle >= this: no surface

flat in vec3 v_position;
flat in vec3 v_normal;
flat in vec3 v_flux;

out vec4 out_radiance;

void main() {
    ivec2 texel = ivec2(gl_FragCoord.xy);
    float triangle = texelFetch(u_triangle, texel, 0).r;
    if (!(triangle < u_triangle_count)) {
        discard;
    }
    TriangleRecord record = triangles[int(triangle)];
    if (record.kind != KIND_DIFFUSE) {
        discard;
    }
    float t = texelFetch(u_distance, texel, 0).r;
    vec3 w_c = pixel_ray(gl_FragCoord.xy);
    vec3 n_view = dot(record.normal, w_c) < 0.0 ? record.normal : -record.normal;
    if (!(dot(n_view, v_normal) > NORMAL_COS_MIN)) {
        discard;  // the other side of a thin wall, or the other face at a corner
    }
    vec3 delta = w_c * t - v_position;
    float d2 = dot(delta, delta);
    float r2 = u_radius * u_radius;
    if (!(d2 < r2)) {
        discard;
    }
#ifdef KERNEL_EPANECHNIKOV
    float kernel = 2.0 * INV_PI / r2 * (1.0 - d2 / r2);
#else
    float kernel = INV_PI / r2;
#endif
    vec3 tau = camera_optical_depth(texel, t);
#ifdef GRID_MEDIA
    vec2 image = vec2(gl_FragCoord.x + u_jitter.x, u_size.y - gl_FragCoord.y + u_jitter.y)
                 / u_size;
    tau += vec3(grid_optical_depth(image, t));
#endif
    vec3 radiance = record.albedo * INV_PI * kernel * v_flux * exp_neg(tau);
    if (any(isnan(radiance)) || any(isinf(radiance))) {
        discard;  // firewall: never blend a non-finite value into the estimate
    }
    out_radiance = vec4(radiance, 1.0);
}

#endif
