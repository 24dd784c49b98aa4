// passes/beams.glsl -- photon beams as camera-facing axial billboards, Beam x Beam 1D kernel.
//
// One instance per beam, four vertices (a triangle strip). Positions are relative to the eye
// (docs/theory.md 4.4: camera-relative float64 on the CPU, then float32), so the eye is the origin.
// The billboard is only a coverage proxy (docs/theory.md 4.3): it contains the beam axis, faces
// the eye, has the conservative half-width w = r D / sqrt(D^2 - r^2) (D = eye-to-line
// distance) and its ends are pushed out by |z| w^2 / D^2, so every pixel whose ray passes
// within r of the beam segment gets a fragment. Each fragment then rebuilds its pixel ray and
// evaluates the exact estimator (docs/theory.md 2.9):
//   K_r(u) sigma_s f(w_b, -w_c) Phi Tr_c(t_b) Tr_b(v_b) / sin(theta)
// for u < r, 0 < t_b < s (the first visible surface), 0 < v_b < length. The closest-point
// parameter comes from the float64-made m as t_b = -(m . n) / |n|^2 (n = w_c x w_b), then
// v_b = t_b cos - b: near parallel this has about 1000x less float32 error than
// (a - b cos) / sin^2, whose two terms cancel.
// Pairs with sin^2(theta) < PARALLEL_EPS use the Beam x Beam 2D form instead (see
// near_parallel_radiance and beamviz/estimators/bb1d.py, which evaluates the same formulas),
// with the disc radius u_parallel_radius. Those rays are not inside the billboards in general
// (a ray nearly parallel to the beam meets the billboard's plane far beyond the segment), so
// they are covered by a second draw: a square around each candidate beam's vanishing point.
//
// Inputs (per instance; see beamviz/gpu/layouts.py BEAM_INSTANCE_DTYPE):
//   in_start   beam start minus eye [m]           in_dir     unit direction
//   in_length  [m]                                in_m       w_b x (start - eye), float64-made
//   in_b       dot(start - eye, w_b), float64-made
//   in_flux    Phi * sigma_s [W/m]                in_sigma_t [1/m]     in_g  HG asymmetry
//   in_grid    1 for a short beam in the grid medium (sigma_s scales with the density at the
//              blur point; its Tr_b/pdf = 1, so in_sigma_t is 0), else 0
//   in_width   the beam's width at its start and end relative to u_radius (adaptive beam
//              widths, docs/theory.md 7; 1 and 1 for fixed ones): the kernel radius at v is
//              u_radius (w0 + (w1 - w0) v / length), as beamviz/estimators/bb1d.py. The
//              billboard is built for the larger end, which bounds the radius on the segment,
//              so its coverage stays conservative; near-parallel discs are u_parallel_radius
//              times the mean width. The billboard's fragments read the widths only in the
//              ADAPTIVE_WIDTHS variant: fixed widths compile without that work.
// Defines: COVER, which draw this program is (COVER_BILLBOARD, the default, or
// COVER_NEAR_PARALLEL; one program per draw, because llvmpipe runs both sides of every branch
// for every fragment, so a uniform switch made each billboard fragment pay for the 2D form);
// KERNEL_EPANECHNIKOV (else box); GRID_MEDIA when the scene has a grid medium (the
// density texture and the deep shadow map are read only then); CAMERA_INTERVAL when the
// homogeneous sigma_t is nonzero in one convex region only, so that every pixel ray meets it
// in one interval at most (gpu/medium_regions.py single_interval_sigma_t): each fragment
// then reads one texel,
// (s, t_in, t_out, 0), instead of the surface distance and the optical-depth layers (on
// llvmpipe every fetch after the first costs about half the plain fill: BENCHMARKS.md
// "Camera optical depth in the beam fragment"); GREY_MEDIA when every medium's sigma_t is the
// same in all channels (one exponential per fragment instead of three); PLAIN_FILL replaces the
// estimator by a constant write on the reference quads (the 1 px guard band of before), so a
// benchmark can measure their bare fill cost; FILL_ONLY writes the constant on the pass's
// own quads, so a benchmark can count the fragments the pass shades.

#include "common/constants.glsl"
#include "common/math.glsl"
#include "common/phase.glsl"
#include "common/transmittance.glsl"
#include "common/camera_depth.glsl"
#include "common/camera_ray.glsl"

// Guard band around the billboard, in pixels (docs/theory.md 4.3): the rasterizer snaps vertices
// to a sub-pixel grid, so a pixel centre just inside the exact extent can fall outside the
// snapped quad. Coverage is decided again per fragment, so over-covering only costs fill, and
// the fill is the pass's cost on llvmpipe (BENCHMARKS.md, "Beam pass fragment cost"): the
// half-width and end extension are exact for the beam's line, so the guard only has to cover
// the snapping, at most 1/32 px at the GL minimum of 4 sub-pixel bits (1/512 px on
// llvmpipe's 8), and float32 rounding of the vertices (~1e-6 of their distance). A quarter
// pixel is 8x that. PLAIN_FILL keeps the 1 px band the pass used before (its reference quads,
// so that the benchmark's "beam / plain" counts the tighter fill as a gain).
#ifndef GUARD_PIXELS
#ifdef PLAIN_FILL
#define GUARD_PIXELS 1.0
#else
#define GUARD_PIXELS 0.25
#endif
#endif
// Eye closer to the beam axis than this many radii: no billboard covers the beam, so the
// instance becomes a full-screen quad (docs/theory.md 4.3 fallback).
#define EYE_INSIDE_FACTOR 1.01
// The two draws of the pass (COVER): the billboards, whose fragments evaluate the 1D
// estimate, and the squares around the beams' vanishing points, whose fragments evaluate the
// near-parallel pairs' 2D form. Each fragment rejects the other kind, so none counts twice.
// COVER_BILLBOARD and COVER_NEAR_PARALLEL are defines from beamviz/gpu/passes/beams.py.
#ifndef COVER
#define COVER COVER_BILLBOARD
#endif

#if defined VERTEX_SHADER

layout(location = IN_START_LOCATION) in vec3 in_start;
layout(location = IN_DIR_LOCATION) in vec3 in_dir;
layout(location = IN_LENGTH_LOCATION) in float in_length;
layout(location = IN_M_LOCATION) in vec3 in_m;
layout(location = IN_B_LOCATION) in float in_b;
layout(location = IN_FLUX_LOCATION) in vec3 in_flux;
layout(location = IN_SIGMA_T_LOCATION) in vec3 in_sigma_t;
layout(location = IN_G_LOCATION) in float in_g;
layout(location = IN_GRID_LOCATION) in float in_grid;
layout(location = IN_WIDTH_LOCATION) in vec2 in_width;

uniform mat4 u_camera_to_clip;  // projection x rotation, for eye-relative positions
uniform float u_radius;
uniform float u_parallel_radius;  // disc radius of near-parallel pairs (>= u_radius)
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
flat out vec2 v_width;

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
    v_width = in_width;
    float radius = u_radius * max(in_width.x, in_width.y);  // the largest on the beam
    float disc_radius = u_parallel_radius * 0.5 * (in_width.x + in_width.y);

    int corner = gl_VertexID & 3;
    float side = (corner & 1) == 0 ? -1.0 : 1.0;
    float lift = (corner & 2) == 0 ? -1.0 : 1.0;
    float dist_to_line = length(in_m);  // |w_b x (start - eye)| = D
#if COVER == COVER_NEAR_PARALLEL
    {
        // Near-parallel rays are those within theta_0 (sin^2 theta_0 = PARALLEL_EPS) of the
        // axis, i.e. the pixels around the beam's vanishing point in front of the eye: a
        // square of directions (points at infinity, w = 0 in) around it. Such a ray comes
        // within disc_radius of a beam point p only if D < |p| sin(theta_0) + disc_radius;
        // every other beam gets a zero-area quad.
        float farthest = max(length(in_start), length(in_start + in_length * in_dir));
        float sin0 = sqrt(PARALLEL_EPS);
        bool candidate = dist_to_line < EYE_INSIDE_FACTOR * (farthest * sin0 + disc_radius);
        vec3 axis = dot(in_dir, u_forward) >= 0.0 ? in_dir : -in_dir;
        vec3 e1, e2;
        orthonormal_basis(axis, e1, e2);
        float spread = candidate ? EYE_INSIDE_FACTOR * sin0 / sqrt(1.0 - PARALLEL_EPS)
                                   + GUARD_PIXELS * u_pixel_angle
                                 : 0.0;
        vec4 clip = u_camera_to_clip * vec4(axis + spread * (side * e1 + lift * e2), 0.0);
        gl_Position = vec4(clip.xy, 0.0, clip.w);
        return;
    }
#else
    if (dist_to_line <= radius * EYE_INSIDE_FACTOR) {
        gl_Position = vec4(side, lift, 0.0, 1.0);
        return;
    }
    vec3 foot = in_start - in_b * in_dir;  // closest point of the line to the eye
    vec3 lateral = in_m / dist_to_line;    // in the billboard plane, perpendicular to the axis
    float d2 = dist_to_line * dist_to_line;
    float half_width = radius * dist_to_line / sqrt(d2 - radius * radius);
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
#endif
}

#elif defined FRAGMENT_SHADER

uniform float u_radius;
uniform float u_parallel_radius;
// The pixel ray's unnormalised direction, affine in the window position (beamviz/gpu/passes/
// beams.py affine_ray_uniforms): the same ray as pixel_ray() without its two divisions and its
// lens branch, which llvmpipe runs for every fragment.
uniform vec3 u_ray_base;
uniform vec3 u_ray_dx;
uniform vec3 u_ray_dy;
#ifdef CAMERA_INTERVAL
uniform sampler2D u_camera_interval;    // (s, t_in, t_out, 0) of each pixel ray
uniform vec3 u_interval_sigma_t;        // sigma_t on [t_in, t_out]; zero elsewhere
#else
uniform sampler2D u_surface_distance;   // r: distance along the pixel ray to the surface
#endif

flat in vec3 v_dir;
flat in float v_length;
flat in vec3 v_m;
flat in float v_start_axial;
flat in vec3 v_w0;
flat in vec3 v_flux;
flat in vec3 v_sigma_t;
flat in float v_g;
flat in float v_grid;
flat in vec2 v_width;

#ifdef GRID_MEDIA
uniform sampler3D u_density;    // grid density, GL_LINEAR, voxel values at voxel centres
uniform vec3 u_grid_min;        // grid box, eye-relative [m]
uniform vec3 u_grid_size;       // grid box extent [m]
#endif

out vec4 out_radiance;

// The image position (0..1 from the left and from the top) of this fragment's pixel ray, for
// the deep shadow map.
vec2 image_position() {
    return vec2(gl_FragCoord.x + u_jitter.x, u_size.y - gl_FragCoord.y + u_jitter.y) / u_size;
}

// What a fragment reads of its pixel, in one fetch: x = s, the distance along the pixel ray
// to the first visible surface; with CAMERA_INTERVAL, (y, z) = (t_in, t_out).
vec4 camera_pixel(ivec2 texel) {
#ifdef CAMERA_INTERVAL
    return texelFetch(u_camera_interval, texel, 0);
#else
    return vec4(texelFetch(u_surface_distance, texel, 0).r, 0.0, 0.0, 0.0);
#endif
}

// Optical depth of both legs: the camera ray to t (every medium, grids from the deep shadow
// map) plus the beam to v (zero sigma_t for short beams in grids); `pixel` is camera_pixel's.
vec3 leg_optical_depth(ivec2 texel, vec4 pixel, float t, float v) {
#ifdef CAMERA_INTERVAL
    vec3 tau = u_interval_sigma_t * (clamp(t, pixel.y, pixel.z) - pixel.y) + v_sigma_t * v;
#else
    vec3 tau = camera_optical_depth(texel, t) + v_sigma_t * v;
#endif
#ifdef GRID_MEDIA
    tau += vec3(grid_optical_depth(image_position(), t));
#endif
    return tau;
}

// sigma_s scale at the eye-relative beam point p: the grid density for short grid beams.
float density_at(vec3 p) {
#ifdef GRID_MEDIA
    if (v_grid > 0.5) {
        vec3 uvw = (p - u_grid_min) / u_grid_size;
        bool inside = all(greaterThanEqual(uvw, vec3(0.0))) && all(lessThanEqual(uvw, vec3(1.0)));
        return inside ? texture(u_density, uvw).r : 0.0;
    }
#endif
    return 1.0;
}

// Beam x Beam 2D (docs/theory.md 2.7) of a near-parallel pair: a box disc of radius R =
// u_parallel_radius times the beam's mean width, perpendicular to the camera ray, integrated
// along the beam over the chord where the beam point is within R of the camera line, the
// beam's segment and 0 < t < s.
// In the axial coordinate z = v + b from the foot P of the eye's perpendicular onto the beam
// line (P = -(w_b x m), float64-made), d(z)^2 = sin^2 z^2 - 2 cos (P.w_c) z + |P x w_c|^2 and
// t(z) = z cos + P.w_c, with no cancellation however small sin^2 is. Returns the radiance
// without the phase function, or a negative value where the chord is empty.
vec3 near_parallel_radiance(vec3 w_c, float sin2, float cos_cb, vec4 pixel, ivec2 texel) {
    float s = pixel.x;
    vec3 foot = -cross(v_dir, v_m);
    float pc = dot(foot, w_c);
    vec3 offset = cross(foot, w_c);
    // d(z)^2 < R^2  <=>  a z^2 + 2 b z + c < 0, roots c/q and q/a (q cancellation-free).
    float a = sin2;
    float b = -cos_cb * pc;
    float disc_radius = u_parallel_radius * 0.5 * (v_width.x + v_width.y);
    float c = dot(offset, offset) - sqr(disc_radius);
    float disc = b * b - a * c;
    float beam_lo = v_start_axial;
    float beam_hi = v_start_axial + v_length;
    float q = -(b + (b >= 0.0 ? 1.0 : -1.0) * safe_sqrt(disc));
    float z0, z1;
    if (a > 0.0 && disc < 0.0) {
        return vec3(-1.0);
    } else if (q == 0.0) {
        if (c >= 0.0) {
            return vec3(-1.0);
        }
        z0 = beam_lo;
        z1 = beam_hi;
    } else {
        float near_root = c / q;
        float far_root = a > 0.0 ? q / a : (q > 0.0 ? beam_hi : beam_lo);
        z0 = max(min(near_root, far_root), beam_lo);
        z1 = min(max(near_root, far_root), beam_hi);
    }
    float za = -pc / cos_cb;
    float zb = (s - pc) / cos_cb;
    z0 = max(z0, min(za, zb));
    z1 = min(z1, max(za, zb));
    if (!(z1 > z0)) {
        return vec3(-1.0);
    }
    float span = z1 - z0;
    vec3 chord;
    if (v_grid > 0.5) {
        // The density varies along the beam: 4-point Gauss-Legendre (numerics.CHORD_*).
        float mid = 0.5 * (z0 + z1);
        float half_span = 0.5 * span;
        vec4 x = vec4(-CHORD_NODE_OUTER, -CHORD_NODE_INNER, CHORD_NODE_INNER, CHORD_NODE_OUTER);
        vec4 w = vec4(CHORD_WEIGHT_OUTER, CHORD_WEIGHT_INNER, CHORD_WEIGHT_INNER,
                      CHORD_WEIGHT_OUTER);
        chord = vec3(0.0);
        for (int k = 0; k < 4; ++k) {
            float z = mid + half_span * x[k];
            vec3 tau = leg_optical_depth(texel, pixel, z * cos_cb + pc, z - v_start_axial);
            chord += w[k] * density_at(foot + z * v_dir) * exp_neg(tau);
        }
        chord *= half_span;
    } else {
        // One medium along the chord: tau is linear, so the integral of exp(-tau) is exact
        // from the two ends, taken from the end where exp(-tau) is largest.
        vec3 tau0 = leg_optical_depth(texel, pixel, z0 * cos_cb + pc, z0 - v_start_axial);
        vec3 tau1 = leg_optical_depth(texel, pixel, z1 * cos_cb + pc, z1 - v_start_axial);
        chord = exp_neg(min(tau0, tau1)) * expm1_neg_over(abs(tau1 - tau0) / span, span);
    }
    return v_flux * chord / (PI * sqr(disc_radius));
}

void main() {
#if defined PLAIN_FILL || defined FILL_ONLY
    out_radiance = vec4(1e-6);
    return;
#endif
    ivec2 texel = ivec2(gl_FragCoord.xy);
    // The pixel ray as the CPU reference builds it; both draws compute it the same way, so
    // each pixel's near-parallel test agrees between them.
    vec3 w_c = normalize(u_ray_base + gl_FragCoord.x * u_ray_dx + gl_FragCoord.y * u_ray_dy);

    vec3 n = cross(w_c, v_dir);
    float sin2 = dot(n, n);  // from the cross product: accurate when nearly parallel
    float cos_cb = dot(w_c, v_dir);
    vec3 radiance;
#if COVER == COVER_NEAR_PARALLEL
    if (!(sin2 < PARALLEL_EPS)) {
        discard;  // the billboards' fragment
    }
    radiance = near_parallel_radiance(w_c, sin2, cos_cb, camera_pixel(texel), texel);
    if (radiance.x < 0.0) {
        discard;
    }
#else
    if (sin2 < PARALLEL_EPS) {
        discard;  // the near-parallel draw's fragment
    }
    {
        float c = dot(w_c, v_m);
#ifdef ADAPTIVE_WIDTHS
        float widest = u_radius * max(v_width.x, v_width.y);
#else
        float widest = u_radius;  // fixed widths: w0 = w1 = 1
#endif
        if (c * c >= widest * widest * sin2) {
            discard;
        }
        float t_closest = -dot(v_m, n) / sin2;          // t_b of docs/theory.md 2.9
        float v_closest = t_closest * cos_cb - v_start_axial;  // v_b
        vec4 pixel = camera_pixel(texel);
        if (!(t_closest > 0.0 && t_closest < pixel.x && v_closest > 0.0
              && v_closest < v_length)) {
            discard;
        }
#ifdef ADAPTIVE_WIDTHS
        // The radius at the blur point, within the widest tested above.
        float radius = u_radius * (v_width.x + (v_width.y - v_width.x) * (v_closest / v_length));
        if (c * c >= radius * radius * sin2) {
            discard;
        }
#else
        float radius = u_radius;
#endif
        float sin_theta = sqrt(sin2);
        float u = abs(c) / sin_theta;
#ifdef KERNEL_EPANECHNIKOV
        float kernel = 0.75 * (1.0 - sqr(u / radius)) / radius;
#else
        float kernel = 0.5 / radius;
#endif
        vec3 tau = leg_optical_depth(texel, pixel, t_closest, v_closest);
#ifdef GREY_MEDIA
        vec3 transmitted = vec3(exp_neg(tau.x));  // the other channels hold the same tau
#else
        vec3 transmitted = exp_neg(tau);
#endif
        radiance = kernel / sin_theta * v_flux * density_at(v_w0 + v_closest * v_dir)
                   * transmitted;
    }
#endif
    // f(w_b, -w_c): cos = -cos_cb, and |w_b x -w_c|^2 = sin2 is already here.
    radiance *= hg_phase_cos_sin2(-cos_cb, sin2, v_g);
    if (any(isnan(radiance)) || any(isinf(radiance))) {
        discard;  // firewall: never blend a non-finite value into the estimate
    }
    out_radiance = vec4(radiance, 1.0);
}

#endif
