// bench/segment_pairs.glsl -- what a GPU compute pass over the secondary camera segments
// would cost: `beamviz bench --camera-paths` times it beside the CPU's evaluation of the same
// segments (beamviz/camera_paths.py). Not part of any render.
//
// One invocation per camera segment (origin, unit direction, length), looping over every
// beam of the pass: the Beam x Beam 1D term of docs/theory.md 2.9,
//   K_r(u) sigma_s f(theta) Phi exp(-sigma_t (t_c + t_b)) / sin(theta),  box kernel,
// with the closest points t_c = ((d x w_b).n) / |n|^2, t_b = ((d x w_c).n) / |n|^2,
// n = w_c x w_b, d = beam start - segment origin. It is the brute-force upper bound of that
// pass (no beam grid to skip far beams) and carries only the arithmetic a real pass would:
// grey sigma_t of the beam's medium on both legs, no medium boundaries along the segment,
// no near-parallel fallback, fixed widths.
#if defined COMPUTE_SHADER
layout(local_size_x = 64) in;

struct Segment { vec4 origin_length; vec4 direction; };
struct Beam { vec4 start_length; vec4 direction_g; vec4 flux_sigma_t; };

layout(std430, binding = 0) readonly buffer Segments { Segment segments[]; };
layout(std430, binding = 1) readonly buffer Beams { Beam beams[]; };
layout(std430, binding = 2) writeonly buffer Radiance { vec4 radiance[]; };

uniform int u_segments;
uniform int u_beams;
uniform float u_radius;

const float INV_4PI = 0.07957747154594767;

void main() {
    uint i = gl_GlobalInvocationID.x;
    if (i >= uint(u_segments)) {
        return;
    }
    vec3 o = segments[i].origin_length.xyz;
    float t_max = segments[i].origin_length.w;
    vec3 w_c = segments[i].direction.xyz;
    vec3 sum = vec3(0.0);
    for (int j = 0; j < u_beams; ++j) {
        vec3 w_b = beams[j].direction_g.xyz;
        vec3 n = cross(w_c, w_b);
        float sin2 = dot(n, n);
        if (sin2 < PARALLEL_EPS) {
            continue;
        }
        vec3 d = beams[j].start_length.xyz - o;
        if (abs(dot(d, n)) * inversesqrt(sin2) >= u_radius) {
            continue;
        }
        float t_c = dot(cross(d, w_b), n) / sin2;
        float t_b = dot(cross(d, w_c), n) / sin2;
        if (t_c <= 0.0 || t_c >= t_max || t_b <= 0.0 || t_b >= beams[j].start_length.w) {
            continue;
        }
        float g = beams[j].direction_g.w;
        float phase = (1.0 - g * g) * INV_4PI * pow(1.0 + g * g + 2.0 * g * dot(w_c, w_b), -1.5);
        sum += beams[j].flux_sigma_t.xyz * phase * exp(-beams[j].flux_sigma_t.w * (t_c + t_b))
               / (2.0 * u_radius * sqrt(sin2));
    }
    radiance[i] = vec4(sum, 0.0);
}
#endif
