// passes/grid_maps.glsl -- this pass's deep shadow maps of the grid medium, marched on the GPU
// (docs/theory.md 5.2; beamviz/gpu/passes/grid_maps.py). One invocation per map texel: its
// ray through a jittered point of the texel, then either the ray's last exit from the grid
// box (EXIT_PASS: the largest of all rays sets the map's far distance) or tau at
// u_samples + 1 evenly spaced distances by the midpoint rule with phase u_offset, as
// beamviz/hetero/depth_table.py march_table does on the CPU.
//
// Rays, as beamviz/hetero/dsm.py build_map (MAP_MODE == MAP_CAMERA) and
// beamviz/hetero/light_maps.py light_rays (MODE_POINT, MODE_SPOT, MODE_DIRECTIONAL) make them:
//   camera       from u_origin along normalize(u_ray_base + a u_ray_da + b u_ray_db), texel
//                (a, b) counted from the image's top-left (the jitter is in u_ray_base); the
//                map is stored rows bottom-first, as the lookups read it;
//   point light  from u_origin along latitude-longitude (u, v) about u_axis;
//   spot light   from u_origin along normalize(u_axis + u_scale ((2u - 1) t + (2v - 1) b));
//   directional  from u_origin + u_scale ((2u - 1) t + (2v - 1) b) along u_axis;
// with (u, v) = (texel + 0.5 + u_jitter) / u_texels. Positions are relative to the grid box's
// min corner (made in float64 on the CPU).
// Defines: MAP_MODE, MAP_CAMERA, MODE_POINT, MODE_SPOT, MODE_DIRECTIONAL, EXIT_BINDING;
// EXIT_PASS for the exit pass.

#include "common/constants.glsl"
#include "common/math.glsl"

#if defined COMPUTE_SHADER

layout(local_size_x = 8, local_size_y = 8) in;

uniform ivec2 u_texels;      // map size (texels across, down)
uniform vec3 u_origin;       // ray origin minus the grid's min corner [m]
uniform vec3 u_grid_size;    // grid box extent [m]
#if MAP_MODE == MAP_CAMERA
uniform vec3 u_ray_base;
uniform vec3 u_ray_da;
uniform vec3 u_ray_db;
#else
uniform vec2 u_jitter;       // ray offset in texels
uniform vec3 u_axis;
uniform vec3 u_tangent;
uniform vec3 u_bitangent;
uniform float u_scale;       // tan of the spot half-angle, or the aperture radius
#endif

#ifdef EXIT_PASS
uniform int u_slot;
layout(std430, binding = EXIT_BINDING) buffer Exits {
    uint exits[];  // float bits of each map's farthest exit (>= 0, so they order as uints)
};
#else
uniform sampler3D u_density;  // GL_LINEAR, CLAMP_TO_EDGE: voxel values at voxel centres
uniform float u_sigma_t;      // the grid's grey sigma_t scale [1/m]
uniform float u_step;         // distance between samples [m]
uniform float u_offset;       // marching phase, in [0, 1) of a step
uniform int u_samples;
layout(r32f, binding = 0) uniform writeonly image3D u_tau;
#endif

// The ray of map texel `texel` (counted as the map is stored).
void map_ray(ivec2 texel, out vec3 origin, out vec3 dir) {
#if MAP_MODE == MAP_CAMERA
    float row = float(u_texels.y - 1 - texel.y);  // rows top-first, as the image's
    origin = u_origin;
    dir = normalize(u_ray_base + float(texel.x) * u_ray_da + row * u_ray_db);
#else
    vec2 uv = (vec2(texel) + 0.5 + u_jitter) / vec2(u_texels);
    vec2 s = 2.0 * uv - 1.0;
    origin = u_origin;
#if MAP_MODE == MODE_DIRECTIONAL
    origin += u_scale * (s.x * u_tangent + s.y * u_bitangent);
    dir = u_axis;
#elif MAP_MODE == MODE_POINT
    float phi = 2.0 * PI * (uv.x - 0.5);
    float cos_theta = s.y;
    float sin_theta = sqrt(max(0.0, 1.0 - cos_theta * cos_theta));
    dir = sin_theta * cos(phi) * u_tangent + sin_theta * sin(phi) * u_bitangent
          + cos_theta * u_axis;
#else
    dir = normalize(u_axis + u_scale * (s.x * u_tangent + s.y * u_bitangent));
#endif
#endif
}

#ifdef EXIT_PASS
// Distance at which the ray has left the grid box [0, u_grid_size] for good (0: it misses).
float grid_exit(vec3 origin, vec3 dir) {
    vec2 ahead = box_interval(origin, dir, vec3(0.0), u_grid_size, 0.0, 3.0e38);
    return ahead.y >= ahead.x ? ahead.y : 0.0;
}
#endif

void main() {
    ivec2 texel = ivec2(gl_GlobalInvocationID.xy);
    if (texel.x >= u_texels.x || texel.y >= u_texels.y) {
        return;
    }
    vec3 origin, dir;
    map_ray(texel, origin, dir);
#ifdef EXIT_PASS
    atomicMax(exits[u_slot], floatBitsToUint(grid_exit(origin, dir)));
#else
    float tau = 0.0;
    imageStore(u_tau, ivec3(texel, 0), vec4(0.0));
    for (int j = 0; j < u_samples; ++j) {
        vec3 uvw = (origin + dir * ((float(j) + u_offset) * u_step)) / u_grid_size;
        bool inside = all(greaterThanEqual(uvw, vec3(0.0))) && all(lessThanEqual(uvw, vec3(1.0)));
        tau += u_step * (inside ? u_sigma_t * texture(u_density, uvw).r : 0.0);
        imageStore(u_tau, ivec3(texel, j + 1), vec4(tau));
    }
#endif
}

#endif
