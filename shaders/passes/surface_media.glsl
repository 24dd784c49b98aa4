// passes/surface_media.glsl -- optical depth of a light leg through the scene's media,
// analytic per fragment (beamviz/gpu/passes/surfaces.py builds the regions).
//
// The scene's media are piecewise homogeneous: each region is the inside of one medium
// boundary (a medium box, or a closed sphere/box shape), and crossing it swaps the medium
// outside it (front) for the one inside (back). So along any segment
//   tau = sum over regions of chord(segment, region) * (sigma_t[back] - sigma_t[front]),
// which is what the CPU's walk through the same boundaries adds up (beamviz/tracing.py),
// nested regions included (a fog sphere inside a fog box). Region kinds:
//   REGION_BOX       an axis-aligned box, lo..hi eye-relative (medium boxes, box shapes)
//   REGION_POLYTOPE  a convex polytope: planes[first .. first + count) hold (n, d) with the
//                    inside n . (x - centre) <= d; centre (field lo) eye-relative, `radius`
//                    a sphere around centre that holds it. A sphere shape is one of these:
//                    the CPU sees its tessellation (icosphere), not the analytic sphere, and
//                    an analytic chord would differ by up to 1.6e-3 of the radius in the
//                    middle and far more near its rim.
// Defines: REGION_COUNT (>= 1 when included), REGION_BINDING (uniform block),
//          PLANE_BINDING (SSBO), REGION_BOX, REGION_POLYTOPE.
//
//   segment_optical_depth(origin, dir, tmax) -> optical depth (rgb, >= 0) of the segment
//       origin + t dir, 0 <= t <= tmax (origin eye-relative [m], dir unit, tmax [m]).

// std140: 4 x 16 bytes (surfaces.py REGION_RECORD_DTYPE).
struct RegionRecord {
    vec3 lo;
    int kind;
    vec3 hi;
    float radius;
    vec3 sigma_t;
    int plane_first;
    int plane_count;
    int pad0;
    int pad1;
    int pad2;
};

layout(std140, binding = REGION_BINDING) uniform RegionBlock {
    RegionRecord regions[REGION_COUNT];
};

layout(std430, binding = PLANE_BINDING) readonly buffer PlaneBlock {
    vec4 planes[];  // xyz: unit outward normal, w: offset from the region centre [m]
};

// Length of [t0, t1] clipped to the box (common/math.glsl box_interval).
float box_chord(vec3 o, vec3 d, float t0, float t1, vec3 lo, vec3 hi) {
    vec2 inside = box_interval(o, d, lo, hi, t0, t1);
    return max(inside.y - inside.x, 0.0);
}

// Length of [0, tmax] inside a convex polytope: the intersection of its half-spaces
// (entering planes raise t_in, leaving planes lower t_out). o is relative to the centre.
float polytope_chord(vec3 o, vec3 d, float tmax, float radius, int first, int count) {
    // The bounding sphere first: most segments miss it, and inside it it brackets the chord.
    float b = dot(o, d);
    float disc = b * b - (dot(o, o) - radius * radius);
    if (disc <= 0.0) {
        return 0.0;
    }
    float h = sqrt(disc);
    float t_in = max(0.0, -b - h);
    float t_out = min(tmax, -b + h);
    for (int k = first; k < first + count && t_in < t_out; ++k) {
        vec4 plane = planes[k];
        float nd = dot(plane.xyz, d);
        float s = plane.w - dot(plane.xyz, o);  // >= 0 where o is inside this half-space
        if (nd > 0.0) {
            t_out = min(t_out, s / nd);
        } else if (nd < 0.0) {
            t_in = max(t_in, s / nd);
        } else if (s < 0.0) {
            return 0.0;
        }
    }
    return max(t_out - t_in, 0.0);
}

vec3 segment_optical_depth(vec3 origin, vec3 dir, float tmax) {
    vec3 tau = vec3(0.0);
    for (int r = 0; r < REGION_COUNT; ++r) {
        float chord = regions[r].kind == REGION_BOX
            ? box_chord(origin, dir, 0.0, tmax, regions[r].lo, regions[r].hi)
            : polytope_chord(origin - regions[r].lo, dir, tmax, regions[r].radius,
                             regions[r].plane_first, regions[r].plane_count);
        tau += regions[r].sigma_t * chord;
    }
    // A region inside another subtracts the outer sigma_t over its chord; rounding may take
    // the sum a hair below zero where the two chords are equal.
    return max(tau, vec3(0.0));
}
