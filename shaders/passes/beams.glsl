// passes/beams.glsl -- photon beams as camera-facing axial billboards, Beam x Beam 1D kernel.
//
// One instance per beam, four vertices (a triangle strip). Positions are relative to the eye
// (theory.md 4.4: camera-relative float64 on the CPU, then float32), so the eye is the origin.
// The billboard is only a coverage proxy (theory.md 4.3): it contains the beam axis, faces
// the eye, has the conservative half-width w = r D / sqrt(D^2 - r^2) (D = eye-to-line
// distance) and its ends are pushed out by |z| w^2 / D^2, so every pixel whose ray passes
// within r of the beam segment gets a fragment. Each fragment then rebuilds its pixel ray and
// evaluates the exact estimator (theory.md 2.9):
//   K_r(u) sigma_s f(w_b, -w_c) Phi Tr_c(t_b) Tr_b(v_b) / sin(theta)
// for u < r, 0 < t_b < s (the first visible surface), 0 < v_b < length.
//
// Inputs (per instance; see beamviz/gpu/layouts.py BEAM_INSTANCE_DTYPE):
//   in_start   beam start minus eye [m]           in_dir     unit direction
//   in_length  [m]                                in_m       w_b x (start - eye), float64-made
//   in_b       dot(start - eye, w_b), float64-made
//   in_flux    Phi * sigma_s [W/m]                in_sigma_t [1/m]     in_g  HG asymmetry
//   in_grid    1 for a short beam in the grid medium (sigma_s scales with the density at the
//              blur point; its Tr_b/pdf = 1, so in_sigma_t is 0), else 0
// Defines: KERNEL_EPANECHNIKOV (else box); GRID_MEDIA when the scene has a grid medium (the
// density texture and the deep shadow map are read only then); PLAIN_FILL replaces the
// estimator by a constant write, so a benchmark can measure the same quads' bare fill cost.

#include "common/constants.glsl"
#include "common/math.glsl"
#include "common/phase.glsl"
#include "common/transmittance.glsl"
#include "common/camera_depth.glsl"
#include "common/camera_ray.glsl"

// Guard band around the billboard, in pixels (theory.md 4.3): the rasterizer snaps vertices
// to a sub-pixel grid, so a pixel centre just inside the exact extent can fall outside the
// snapped quad. Coverage is decided again per fragment, so over-covering only costs fill.
#define GUARD_PIXELS 1.0
// Eye closer to the beam axis than this many radii: no billboard covers the beam, so the
// instance becomes a full-screen quad (theory.md 4.3 fallback).
#define EYE_INSIDE_FACTOR 1.01

#if defined VERTEX_SHADER

layout(location = 0) in vec3 in_start;
layout(location = 1) in vec3 in_dir;
layout(location = 2) in float in_length;
layout(location = 3) in vec3 in_m;
layout(location = 4) in float in_b;
layout(location = 5) in vec3 in_flux;
layout(location = 6) in vec3 in_sigma_t;
layout(location = 7) in float in_g;
layout(location = 8) in float in_grid;

uniform mat4 u_camera_to_clip;  // projection x rotation, for eye-relative positions
uniform float u_radius;
uniform float u_pixel_angle;    // pixel footprint per metre of depth: 2 tan(fov/2) / height

flat out vec3 v_dir;
flat out float v_length;
flat out vec3 v_m;
flat out float v_start_axial;
flat out vec3 v_w0;
flat out vec3 v_flux;
flat out vec3 v_sigma_t;
flat out float v_g;
flat out float v_grid;

void main() {
    v_dir = in_dir;
    v_length = in_length;
    v_m = in_m;
    v_start_axial = in_b;
    v_w0 = in_start;
    v_flux = in_flux;
    v_sigma_t = in_sigma_t;
    v_g = in_g;
    v_grid = in_grid;

    int corner = gl_VertexID & 3;
    float side = (corner & 1) == 0 ? -1.0 : 1.0;
    float dist_to_line = length(in_m);  // |w_b x (start - eye)| = D
    if (dist_to_line <= u_radius * EYE_INSIDE_FACTOR) {
        gl_Position = vec4(side, (corner & 2) == 0 ? -1.0 : 1.0, 0.0, 1.0);
        return;
    }
    vec3 foot = in_start - in_b * in_dir;  // closest point of the line to the eye
    vec3 lateral = in_m / dist_to_line;    // in the billboard plane, perpendicular to the axis
    float d2 = dist_to_line * dist_to_line;
    float half_width = u_radius * dist_to_line / sqrt(d2 - u_radius * u_radius);
    float grow = 1.0 + half_width * half_width / d2;
    float z0 = in_b;                       // beam ends measured along the axis from the foot
    float z1 = in_b + in_length;
    float z = (corner & 2) == 0 ? min(z0, z0 * grow) : max(z1, z1 * grow);
    vec3 axis_point = foot + z * in_dir;
    float guard = GUARD_PIXELS * u_pixel_angle * max(dot(axis_point, u_forward), 0.0);
    z += (corner & 2) == 0 ? -guard : guard;
    vec3 p = foot + z * in_dir + side * (half_width + guard) * lateral;
    vec4 clip = u_camera_to_clip * vec4(p, 1.0);
    // z = 0 keeps every vertex inside the depth range, so the only clipping is against the
    // eye plane (w > 0): beams through the near plane and behind the eye stay correct.
    gl_Position = vec4(clip.xy, 0.0, clip.w);
}

#elif defined FRAGMENT_SHADER

uniform float u_radius;
uniform sampler2D u_surface_distance;   // r: distance along the pixel ray to the surface

flat in vec3 v_dir;
flat in float v_length;
flat in vec3 v_m;
flat in float v_start_axial;
flat in vec3 v_w0;
flat in vec3 v_flux;
flat in vec3 v_sigma_t;
flat in float v_g;
flat in float v_grid;

#ifdef GRID_MEDIA
uniform sampler3D u_density;    // grid density, GL_LINEAR, voxel values at voxel centres
uniform vec3 u_grid_min;        // grid box, eye-relative [m]
uniform vec3 u_grid_size;       // grid box extent [m]
#endif

out vec4 out_radiance;

void main() {
#ifdef PLAIN_FILL
    out_radiance = vec4(1e-6);
    return;
#endif
    ivec2 texel = ivec2(gl_FragCoord.xy);
    vec3 w_c = pixel_ray(gl_FragCoord.xy);  // as the CPU reference builds it

    vec3 n = cross(w_c, v_dir);
    float sin2 = dot(n, n);  // from the cross product: accurate when nearly parallel
    if (sin2 < PARALLEL_EPS) {
        discard;
    }
    float c = dot(w_c, v_m);
    if (c * c >= u_radius * u_radius * sin2) {
        discard;
    }
    float cos_cb = dot(w_c, v_dir);
    float a = dot(w_c, v_w0);
    float t_closest = (a - v_start_axial * cos_cb) / sin2;  // t_b of theory.md 2.9
    float v_closest = (a * cos_cb - v_start_axial) / sin2;  // v_b
    float s = texelFetch(u_surface_distance, texel, 0).r;
    if (!(t_closest > 0.0 && t_closest < s && v_closest > 0.0 && v_closest < v_length)) {
        discard;
    }
    float sin_theta = sqrt(sin2);
    float u = abs(c) / sin_theta;
#ifdef KERNEL_EPANECHNIKOV
    float kernel = 0.75 * (1.0 - sqr(u / u_radius)) / u_radius;
#else
    float kernel = 0.5 / u_radius;
#endif
    float phase = hg_phase_dirs(v_dir, -w_c, v_g);
    vec3 tau = camera_optical_depth(texel, t_closest) + v_sigma_t * v_closest;
    vec3 flux = v_flux;
#ifdef GRID_MEDIA
    vec2 image = vec2(gl_FragCoord.x + u_jitter.x, u_size.y - gl_FragCoord.y + u_jitter.y)
                 / u_size;
    tau += vec3(grid_optical_depth(image, t_closest));
    if (v_grid > 0.5) {  // sigma_s at the blur point
        vec3 uvw = (v_w0 + v_closest * v_dir - u_grid_min) / u_grid_size;
        bool inside = all(greaterThanEqual(uvw, vec3(0.0))) && all(lessThanEqual(uvw, vec3(1.0)));
        flux *= inside ? texture(u_density, uvw).r : 0.0;
    }
#endif
    vec3 radiance = kernel * phase / sin_theta * flux * exp_neg(tau);
    if (any(isnan(radiance)) || any(isinf(radiance))) {
        discard;  // firewall: never blend a non-finite value into the estimate
    }
    out_radiance = vec4(radiance, 1.0);
}

#endif
