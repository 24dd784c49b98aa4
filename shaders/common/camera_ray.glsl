// common/camera_ray.glsl -- the pass's pixel rays, the same as beamviz/camera.py builds them.
//
// Positions in every pass are relative to the pass's ray origin (the eye, or this pass's
// lens point), so the origin is 0. A pixel's pinhole direction d goes through its jittered
// pixel centre; with a thin lens the ray instead aims from the lens point at the point
// where the pinhole ray from the lens centre meets the focus plane:
//   w = normalize(focus * d - lens_offset),  d = forward + x right' + y up'.
//
//   pixel_ray(frag_xy) -> unit direction for window position frag_xy (gl_FragCoord.xy: a
//                         pixel centre, rows counted up from the bottom).
// Uniforms are set by beamviz/gpu/camera_uniforms.py.

uniform vec3 u_forward;         // camera basis, world axes
uniform vec3 u_right_scaled;    // right * tan(fov/2) * aspect
uniform vec3 u_up_scaled;       // up * tan(fov/2)
uniform vec2 u_jitter;          // sub-pixel offset in pixels (x right, y down the image)
uniform vec2 u_size;            // image size in pixels
uniform vec3 u_lens_offset;     // lens point minus lens centre [m] (zero for a pinhole)
uniform float u_focus_distance; // along the view axis [m]; 0 for a pinhole

vec3 pixel_ray(vec2 frag_xy) {
    float row_from_top = u_size.y - frag_xy.y;
    float x = 2.0 * (frag_xy.x + u_jitter.x) / u_size.x - 1.0;
    float y = 1.0 - 2.0 * (row_from_top + u_jitter.y) / u_size.y;
    vec3 d = u_forward + x * u_right_scaled + y * u_up_scaled;
    if (u_focus_distance > 0.0) {
        d = u_focus_distance * d - u_lens_offset;
    }
    return normalize(d);
}
