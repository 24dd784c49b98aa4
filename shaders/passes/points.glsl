// passes/points.glsl -- photon points as camera-facing disc splats, Beam x Point 2D kernel.
//
// One instance per photon, four vertices (a triangle strip). Positions are relative to the
// eye (docs/theory.md 4.4: camera-relative float64 on the CPU, then float32), so the eye is the
// origin. The quad is only a coverage proxy, like the beam billboards (docs/theory.md 4.3): the
// pixel rays that pass within r of a point at distance D > r form a cone of half-angle
// asin(r / D) around its direction, which crosses the plane through the point
// perpendicular to that direction in a disc of radius w = r D / sqrt(D^2 - r^2). The quad
// is the square around that disc, grown by a guard band, so every pixel whose ray passes
// within r of the point gets a fragment. Each fragment then rebuilds its pixel ray and
// evaluates the exact beam radiance estimate term (docs/theory.md 2.2):
//   K2(d_i) Tr_c(t_i) f(w_i, -w_c) Phi_i      for d_i < r, 0 < t_i < s,
// t_i in a scattering interval of the ray (as the CPU's CameraLeg restricts it), with
// t_i = (x_i - eye).w_c and d_i = |(x_i - eye) x w_c| (no cancellation far from the eye).
// Points carry power with sigma_s / sigma_t folded in, so there is no sigma_s (docs/theory.md 1).
//
// Near plane and eye: every vertex has z = 0 in clip space, so the only clipping is against
// the eye plane (w > 0). A pixel ray in the cone meets the quad's plane at a point in
// front of the eye plane (at D / cos(angle to the point) > 0 along a ray that itself points
// forward), so the clipped quad still covers every such ray, also for points beside or
// behind the eye. When the eye is inside (or nearly inside) a point's
// ball, no finite quad covers it and the instance becomes a full-screen quad.
//
// Inputs (per instance; see beamviz/gpu/layouts.py POINT_INSTANCE_DTYPE):
//   in_position  photon position minus eye [m]     in_dir   unit travel direction w_i
//   in_flux      Phi_i [W]                         in_g     HG asymmetry of its medium
// Defines: KERNEL_EPANECHNIKOV (else box). Homogeneous media only: the camera leg's optical
// depth is read from the per-pixel layers of common/camera_depth.glsl.

#include "common/constants.glsl"
#include "common/math.glsl"
#include "common/phase.glsl"
#include "common/transmittance.glsl"
#include "common/camera_depth.glsl"
#include "common/camera_ray.glsl"

// Guard band around the quad, in pixels (docs/theory.md 4.3): the rasterizer snaps vertices to
// a sub-pixel grid, so a pixel centre just inside the exact extent can fall outside the
// snapped quad. Coverage is decided again per fragment, so over-covering only costs fill.
#define GUARD_PIXELS 1.0
// Eye closer to the point than this many radii: full-screen quad (the half-width w above
// grows without bound as D -> r).
#define EYE_INSIDE_FACTOR 1.01

#if defined VERTEX_SHADER

layout(location = IN_POSITION_LOCATION) in vec3 in_position;
layout(location = IN_DIR_LOCATION) in vec3 in_dir;
layout(location = IN_FLUX_LOCATION) in vec3 in_flux;
layout(location = IN_G_LOCATION) in float in_g;

uniform mat4 u_camera_to_clip;  // projection x rotation, for eye-relative positions
uniform float u_radius;
uniform float u_pixel_angle;    // pixel footprint per metre of depth: 2 tan(fov/2) / height

flat out vec3 v_position;
flat out vec3 v_dir;
flat out vec3 v_flux;
flat out float v_g;

void main() {
    v_position = in_position;
    v_dir = in_dir;
    v_flux = in_flux;
    v_g = in_g;

    int corner = gl_VertexID & 3;
    vec2 side = vec2((corner & 1) == 0 ? -1.0 : 1.0, (corner & 2) == 0 ? -1.0 : 1.0);
    float dist = length(in_position);  // D
    if (dist <= u_radius * EYE_INSIDE_FACTOR) {
        gl_Position = vec4(side, 0.0, 1.0);
        return;
    }
    vec3 e1, e2;
    orthonormal_basis(in_position / dist, e1, e2);
    // The gnomonic projection never shrinks angles, so GUARD_PIXELS pixels of image at the
    // centre (u_pixel_angle D of world at distance D) are at least that many anywhere.
    float half_width = u_radius * dist / sqrt(dist * dist - u_radius * u_radius)
                       + GUARD_PIXELS * u_pixel_angle * dist;
    vec3 p = in_position + half_width * (side.x * e1 + side.y * e2);
    vec4 clip = u_camera_to_clip * vec4(p, 1.0);
    gl_Position = vec4(clip.xy, 0.0, clip.w);
}

#elif defined FRAGMENT_SHADER

uniform float u_radius;
uniform sampler2D u_surface_distance;   // r: distance along the pixel ray to the surface

flat in vec3 v_position;
flat in vec3 v_dir;
flat in vec3 v_flux;
flat in float v_g;

out vec4 out_radiance;

void main() {
    ivec2 texel = ivec2(gl_FragCoord.xy);
    vec3 w_c = pixel_ray(gl_FragCoord.xy);  // as the CPU reference builds it

    float t = dot(v_position, w_c);      // t_i of docs/theory.md 2.2
    vec3 off_axis = cross(v_position, w_c);
    float d2 = dot(off_axis, off_axis);  // d_i^2
    float r2 = u_radius * u_radius;
    float s = texelFetch(u_surface_distance, texel, 0).r;
    if (!(d2 < r2 && t > 0.0 && t < s) || !camera_scatters(texel, t)) {
        discard;
    }
#ifdef KERNEL_EPANECHNIKOV
    float kernel = 2.0 * INV_PI * (1.0 - d2 / r2) / r2;
#else
    float kernel = INV_PI / r2;
#endif
    float phase = hg_phase_dirs(v_dir, -w_c, v_g);
    vec3 radiance = kernel * phase * v_flux * exp_neg(camera_optical_depth(texel, t));
    if (any(isnan(radiance)) || any(isinf(radiance))) {
        discard;  // firewall: never blend a non-finite value into the estimate
    }
    out_radiance = vec4(radiance, 1.0);
}

#endif
