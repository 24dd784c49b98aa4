// passes/surface_common.glsl -- what the surface programs share: their epsilons, the
// per-triangle record, and the pixel ray.
//
// The record layouts mirror numpy dtypes in beamviz/gpu/passes/surfaces.py (STYLE.md rule 4);
// their binding points and the material codes arrive as defines from there:
//   TRIANGLE_BINDING   SSBO binding of the per-triangle records
//   KIND_DIFFUSE       material code of diffuse surfaces (beamviz/scene/prepare.py)
//
//   TriangleRecord     normal: unit geometric normal (front side), world axes
//                      kind:   NULL / DIFFUSE / MIRROR / DIELECTRIC code of its surface
//                      albedo: diffuse albedo (rgb), 0 for other kinds
//                      normal_a, normal_b, normal_c: unit shading normals at its three
//                              corners, front side (PreparedScene.vertex_normal)
//   surface_pixel_ray(frag_xy) -> unit direction of the pixel ray through window position
//                      frag_xy (gl_FragCoord.xy), eye-relative world axes, rebuilt exactly
//                      like beamviz/camera.py pixel_directions (and passes/beams.glsl).
//
// Epsilons (float, overridable by a define of the same name; kept next to what they guard,
// as common/constants.glsl does for the shared ones):
//   PLANE_GRAZING_EPS    |dot(normal, ray)| below which the ray-plane distance of a fragment
//                        (surfaces.glsl) would divide by ~0; the fragment then falls back to
//                        the length of its interpolated position. Default 1e-6: a triangle
//                        that edge-on covers no pixel centre in practice.
//   SHADOW_BIAS_TEXELS   Slope-scaled shadow bias (passes/shadow_lookup.glsl), in shadow
//                        texel footprints. The map holds the distance seen through a texel
//                        centre, up to half a texel diagonal (0.71 footprints) away from the
//                        receiver's own light ray; on the receiver's plane that moves the
//                        stored distance by at most 0.71 footprint * tan(theta), theta the
//                        light's incidence angle. Default 1.5 covers that and the rasterizer's
//                        sub-pixel snapping with margin.
//   SHADOW_SLOPE_MAX     Cap on tan(theta) in the bias (theta -> 90 deg at grazing light would
//                        make the bias unbounded and let every occluder through). Default 8.
//   SHADOW_BIAS_RELATIVE Bias part proportional to the light distance: the receiver distance
//                        (eye-relative float32) and the map (light-relative float32) round
//                        differently, ~1e-7 relative each. Default 1e-5.

#ifndef PLANE_GRAZING_EPS
#define PLANE_GRAZING_EPS 1e-6
#endif

#ifndef SHADOW_BIAS_TEXELS
#define SHADOW_BIAS_TEXELS 1.5
#endif

#ifndef SHADOW_SLOPE_MAX
#define SHADOW_SLOPE_MAX 8.0
#endif

#ifndef SHADOW_BIAS_RELATIVE
#define SHADOW_BIAS_RELATIVE 1e-5
#endif

// std430: vec3 + int, then four vec3 + float -> 80 bytes (surfaces.py TRIANGLE_RECORD_DTYPE).
struct TriangleRecord {
    vec3 normal;
    int kind;
    vec3 albedo;
    float pad0;
    vec3 normal_a;
    float pad1;
    vec3 normal_b;
    float pad2;
    vec3 normal_c;
    float pad3;
};

layout(std430, binding = TRIANGLE_BINDING) readonly buffer TriangleBlock {
    TriangleRecord triangles[];
};

#include "common/camera_ray.glsl"

vec3 surface_pixel_ray(vec2 frag_xy) {
    return pixel_ray(frag_xy);  // the CPU's pixel rays, thin lens included
}
