// passes/surface_grid.glsl -- the grid medium's optical depth on a surface's light leg, from
// the light-space deep shadow maps of beamviz/hetero/light_maps.py (GRID_MEDIA only).
//
// Light i's map u_light_depth[i] holds tau at slices k * far / S along rays leaving the light:
// mode 0 (point) by latitude-longitude about the frame's axis, mode 1 (spot) over a
// perspective square of half-width tan(cone) (u_light_scale), mode 2 (directional) from a
// square of half-width u_light_scale over the aperture. The rays were jittered by
// u_light_jitter texels; lookups undo that shift and interpolate trilinearly (linear in tau).
//
//   light_grid_depth(i, p, light_position) -> tau of the grid between light i and the
//                                             eye-relative point p [dimensionless, >= 0].

#define LIGHT_MODE_POINT 0
#define LIGHT_MODE_SPOT 1

layout(binding = LIGHT_DEPTH_UNIT) uniform sampler3D u_light_depth[LIGHT_COUNT];
uniform int u_light_mode[LIGHT_COUNT];
uniform vec3 u_light_axis[LIGHT_COUNT];
uniform vec3 u_light_tangent[LIGHT_COUNT];
uniform vec3 u_light_bitangent[LIGHT_COUNT];
uniform float u_light_scale[LIGHT_COUNT];
uniform float u_light_far[LIGHT_COUNT];
uniform vec2 u_light_jitter[LIGHT_COUNT];

float light_grid_depth(int i, vec3 p, vec3 light_position) {
    if (!(u_light_far[i] > 0.0)) {
        return 0.0;  // no ray of this light meets the grid
    }
    vec3 rel = p - light_position;
    vec3 local = vec3(dot(rel, u_light_tangent[i]), dot(rel, u_light_bitangent[i]),
                      dot(rel, u_light_axis[i]));
    vec2 uv;
    float dist;
    if (u_light_mode[i] == LIGHT_MODE_POINT) {
        dist = length(local);
        vec3 d = local / max(dist, 1e-30);
        uv = vec2(atan(d.y, d.x) * INV_2PI + 0.5, 0.5 * (d.z + 1.0));
    } else if (u_light_mode[i] == LIGHT_MODE_SPOT) {
        dist = length(local);
        uv = 0.5 * (local.xy / (max(local.z, 1e-30) * u_light_scale[i]) + 1.0);
    } else {
        dist = local.z;
        uv = 0.5 * (local.xy / u_light_scale[i] + 1.0);
    }
    ivec3 size = textureSize(u_light_depth[i], 0);
    uv -= u_light_jitter[i] / vec2(size.xy);
    float slices = float(size.z - 1);
    float w = (clamp(dist / u_light_far[i], 0.0, 1.0) * slices + 0.5) / float(size.z);
    return texture(u_light_depth[i], vec3(uv, w)).r;
}
