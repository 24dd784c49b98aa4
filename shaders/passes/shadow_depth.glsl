// passes/shadow_depth.glsl -- one shadow-map tile: linear distance from a light to the
// nearest surface (beamviz/gpu/passes/surfaces.py ShadowMap builds these once per scene).
//
// Every non-NULL triangle is drawn, two-sided: diffuse, mirror and dielectric surfaces all
// stop shadow rays, as in the CPU reference (beamviz/estimators/surface_direct.py).
// Positions are relative to the light (the aperture centre for a directional light), made
// in float64 on the CPU and then rounded to float32.
//
//   out_distance  perspective tiles (spot, point-light cube faces): |p| [m], the distance
//                 from the light; orthographic tiles (directional): dot(p, u_axis) [m], the
//                 distance from the aperture plane along the light's direction.
// The depth test compares out_distance / u_depth_range (gl_FragDepth, linear, see
// passes/surfaces.glsl for why not the projective depth). Cleared to FAR: no occluder.
//
// Inputs: in_position (location POSITION_LOCATION): vertex minus light [m].
// Uniforms: u_light_to_clip (tile projection x rotation), u_axis (unit light direction,
//           orthographic only), u_orthographic, u_depth_range [m].

#if defined VERTEX_SHADER

layout(location = POSITION_LOCATION) in vec3 in_position;

uniform mat4 u_light_to_clip;

out vec3 v_position;

void main() {
    v_position = in_position;
    gl_Position = u_light_to_clip * vec4(in_position, 1.0);
}

#elif defined FRAGMENT_SHADER

uniform vec3 u_axis;
uniform bool u_orthographic;
uniform float u_depth_range;

in vec3 v_position;

out float out_distance;

void main() {
    float d = u_orthographic ? dot(v_position, u_axis) : length(v_position);
    out_distance = d;
    gl_FragDepth = clamp(d / u_depth_range, 0.0, 1.0);
}

#endif
