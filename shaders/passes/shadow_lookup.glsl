// passes/shadow_lookup.glsl -- the lights of the surface pass and their shadow-map test.
//
// Layouts mirror beamviz/gpu/passes/surfaces.py (LIGHT_RECORD_DTYPE, std140; STYLE.md
// rule 4). Defines from there: LIGHT_COUNT (>= 1), LIGHT_BINDING (uniform block binding),
// SHADOW_UNIT (texture unit of u_shadow_map[0]; light i uses SHADOW_UNIT + i),
// MAP_PERSPECTIVE / MAP_CUBE / MAP_ORTHOGRAPHIC (tile layouts), and the LIGHT_* kinds.
//
//   LightRecord      position   eye-relative light position (aperture centre for a
//                               directional light) [m]; kind: LIGHT_POINT/SPOT/DIRECTIONAL
//                    direction  unit spot axis / travel direction; cos_max: spot cone
//                    intensity  W/sr (point, spot) or irradiance W/m^2 (directional);
//                               aperture_radius [m] (directional)
//                    map_right, map_up, map_back: rows of the map's rotation (perspective,
//                               orthographic); map_scale: tan of the map's half-angle
//                               (perspective) or its half-width [m] (orthographic)
//                    texel_a + texel_b * d: world size [m] of one shadow texel at light
//                               distance d (the bias footprint)
//                    map_mode, map_resolution: layout and texels per tile side
//
//   shadow_visible(i, origin, receiver_distance, cos_theta) -> true when light i reaches
//       the receiver at `origin` (eye-relative, already offset off its surface), i.e. no
//       surface in the map lies nearer the light than receiver_distance - bias.
//       receiver_distance: |origin - light| (point, spot) or the distance to the aperture
//       plane (directional) [m]; cos_theta in (0, 1]: the receiver's cosine to the light.
//
// Bias (slope-scaled, constants in surface_common.glsl):
//   bias = SHADOW_BIAS_TEXELS * footprint * (1 + min(tan theta, SHADOW_SLOPE_MAX))
//        + SHADOW_BIAS_RELATIVE * receiver_distance
// The receiver's own surface, stored one texel centre away, is then never taken for an
// occluder unless the light grazes it beyond SHADOW_SLOPE_MAX; the price is that occluders
// within the bias of the receiver (contact shadows) are missed. Both show only at shadow
// edges, as does the map's texel quantisation of the shadow outline.
//
// A point light's map is a cube: six perspective tiles of 90 degrees in a 3 x 2 atlas, face
// f = 2 * axis + (component < 0) chosen by the major axis of (receiver - light), stored at
// tile (f % 3, f / 3); u_cube_right/up/back[f] are the face rotations (from Python).

#include "common/math.glsl"
#include "passes/surface_common.glsl"

struct LightRecord {
    vec3 position;
    int kind;
    vec3 direction;
    float cos_max;
    vec3 intensity;
    float aperture_radius;
    vec3 map_right;
    float map_scale;
    vec3 map_up;
    float texel_a;
    vec3 map_back;
    float texel_b;
    int map_mode;
    int map_resolution;
    float pad0;
    float pad1;
};

layout(std140, binding = LIGHT_BINDING) uniform LightBlock {
    LightRecord lights[LIGHT_COUNT];
};

layout(binding = SHADOW_UNIT) uniform sampler2D u_shadow_map[LIGHT_COUNT];

uniform vec3 u_cube_right[6];
uniform vec3 u_cube_up[6];
uniform vec3 u_cube_back[6];

int cube_face(vec3 v) {
    vec3 a = abs(v);
    if (a.x >= a.y && a.x >= a.z) {
        return v.x >= 0.0 ? 0 : 1;
    }
    if (a.y >= a.z) {
        return v.y >= 0.0 ? 2 : 3;
    }
    return v.z >= 0.0 ? 4 : 5;
}

bool shadow_visible(int i, vec3 origin, float receiver_distance, float cos_theta) {
    vec3 v = origin - lights[i].position;
    vec2 uv;
    ivec2 tile = ivec2(0);
    if (lights[i].map_mode == MAP_CUBE) {
        int f = cube_face(v);
        vec3 q = vec3(dot(u_cube_right[f], v), dot(u_cube_up[f], v), dot(u_cube_back[f], v));
        uv = q.xy / -q.z;  // -q.z = |major component| > 0
        tile = ivec2(f % 3, f / 3);
    } else {
        vec3 q = vec3(dot(lights[i].map_right, v), dot(lights[i].map_up, v),
                      dot(lights[i].map_back, v));
        uv = lights[i].map_mode == MAP_ORTHOGRAPHIC ? q.xy / lights[i].map_scale
                                                    : q.xy / (-q.z * lights[i].map_scale);
    }
    // The rasterizer's mapping: NDC -1..1 -> texels 0..res, texel k has its centre at k + 0.5.
    int res = lights[i].map_resolution;
    ivec2 texel = clamp(ivec2(floor((uv * 0.5 + 0.5) * float(res))), ivec2(0), ivec2(res - 1));
    float stored = texelFetch(u_shadow_map[i], tile * res + texel, 0).r;
    float footprint = lights[i].texel_a + lights[i].texel_b * receiver_distance;
    float tan_theta = min(safe_sqrt(1.0 - cos_theta * cos_theta) / cos_theta, SHADOW_SLOPE_MAX);
    float bias = SHADOW_BIAS_TEXELS * footprint * (1.0 + tan_theta)
               + SHADOW_BIAS_RELATIVE * receiver_distance;
    return receiver_distance - bias <= stored;
}
