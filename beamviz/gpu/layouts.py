"""GPU data layouts, with Python as their single source of truth (STYLE.md rule 4).

- Per-instance vertex formats: `BEAM_INSTANCE_DTYPE` (passes/beams.glsl),
  `POINT_INSTANCE_DTYPE` (passes/points.glsl) and `SURFACE_PHOTON_INSTANCE_DTYPE`
  (passes/surface_photons.glsl); each one's field order is the attribute location order.
- Block records of the surface passes, laid out by `glsl_struct` from their GLSL member
  types under std140 or std430 rules (no byte offset is written by hand), and the binding
  points, texture units and codes that reach GLSL as defines.

Every eye-relative quantity is formed in float64 on the CPU and only then rounded to
float32, so precision holds far from the origin (docs/theory.md §6).
"""

from __future__ import annotations

import numpy as np

from beamviz.beams import BeamBatch, PointBatch, SurfacePhotonBatch
from beamviz.scene.prepare import MediaTable

BEAM_INSTANCE_DTYPE = np.dtype([
    ("start", np.float32, 3),    # location 0: beam start - eye, m
    ("dir", np.float32, 3),      # location 1: unit direction
    ("length", np.float32),      # location 2: m
    ("m", np.float32, 3),        # location 3: ω_b × (start - eye), m (|m| = eye-line distance)
    ("b", np.float32),           # location 4: (start - eye)·ω_b, m
    ("flux", np.float32, 3),     # location 5: Φ σs, W/m
    ("sigma_t", np.float32, 3),  # location 6: 1/m
    ("g", np.float32),           # location 7: HG asymmetry
    ("grid", np.float32),        # location 8: 1 for a short beam in the grid medium, else 0
    ("width", np.float32, 2),    # location 9: width at the start and end relative to r_1
])



POINT_INSTANCE_DTYPE = np.dtype([
    ("position", np.float32, 3),  # location 0: photon position - eye, m
    ("dir", np.float32, 3),       # location 1: unit travel direction ω_i
    ("flux", np.float32, 3),      # location 2: Φ_i, W (σs/σt already folded in, docs/theory.md §1)
    ("g", np.float32),            # location 3: HG asymmetry of the photon's medium
])



def instance_attributes(dtype: np.dtype) -> tuple[tuple[str, int], ...]:
    """The vertex attributes of per-instance records of `dtype`: ("in_<field>", float
    count) per float32 field, in location order (the dtype's field order)."""
    return tuple((f"in_{name}", int(np.prod(dtype.fields[name][0].shape)))
                 for name in dtype.names)


def attribute_locations(dtype: np.dtype) -> dict[str, int]:
    """The defines that place each attribute of `dtype` (IN_<FIELD>_LOCATION = its index),
    so a shader declares `layout(location = IN_START_LOCATION) in vec3 in_start;` and never
    a number of its own."""
    return {f"IN_{name.upper()}_LOCATION": i for i, name in enumerate(dtype.names)}


def instance_vertex_content(program, buffer, dtype: np.dtype) -> tuple:
    """The (buffer, format, *names) tuple of moderngl.vertex_array for per-instance records
    of `dtype`.

    Attributes a program variant does not use (the compiler drops them) are skipped as
    padding, so every variant reads the same buffer layout.
    """
    formats, names = [], []
    for name, floats in instance_attributes(dtype):
        if name in program:
            formats.append(f"{floats}f")
            names.append(name)
        else:
            formats.append(f"{4 * floats}x")
    return (buffer, " ".join(formats) + " /i", *names)


def beam_vertex_content(program, buffer) -> tuple:
    """`instance_vertex_content` of the beam instances (BEAM_INSTANCE_DTYPE)."""
    return instance_vertex_content(program, buffer, BEAM_INSTANCE_DTYPE)


def point_vertex_content(program, buffer) -> tuple:
    """`instance_vertex_content` of the photon point instances (POINT_INSTANCE_DTYPE)."""
    return instance_vertex_content(program, buffer, POINT_INSTANCE_DTYPE)


def surface_photon_vertex_content(program, buffer) -> tuple:
    """`instance_vertex_content` of the surface photon instances."""
    return instance_vertex_content(program, buffer, SURFACE_PHOTON_INSTANCE_DTYPE)


def pack_beams(beams: BeamBatch, eye: np.ndarray, media: MediaTable,
               widths: np.ndarray | None = None) -> np.ndarray:
    """Beam instances (B,) of BEAM_INSTANCE_DTYPE for a camera at `eye` (float64); `widths`
    (B, 2) relative to r_1 with adaptive beam widths (`progressive.relative_widths`), else
    every beam's are 1."""
    out = np.zeros(len(beams), BEAM_INSTANCE_DTYPE)
    # Values below float32's range (a 1e-300 m beam, the power left after σt·ℓ ~ 1e3)
    # flush to zero on the cast, which is what they contribute anyway.
    with np.errstate(under="ignore"):
        _pack(out, beams, eye, media)
    out["width"] = 1.0 if widths is None else widths
    return out


def _pack(out: np.ndarray, beams: BeamBatch, eye: np.ndarray, media: MediaTable) -> None:
    w0 = beams["origin"] - eye
    direction = beams["direction"]
    medium = beams["medium"]
    out["start"] = w0
    out["dir"] = direction
    out["length"] = beams["length"]
    out["m"] = np.cross(direction, w0)
    out["b"] = np.einsum("bc,bc->b", w0, direction)
    out["flux"] = beams["power"] * media.sigma_s[medium]  # × density at the blur point in grids
    out["sigma_t"] = media.sigma_t_uniform[medium]  # short beams in grids: Tr_b/pdf = 1
    out["g"] = media.g[medium]
    out["grid"] = media.heterogeneous[medium]


def pack_points(points: PointBatch, eye: np.ndarray, media: MediaTable) -> np.ndarray:
    """Photon point instances (P,) of POINT_INSTANCE_DTYPE for a camera at `eye` (float64)."""
    out = np.zeros(len(points), POINT_INSTANCE_DTYPE)
    with np.errstate(under="ignore"):  # powers below float32's range flush to zero, as above
        out["position"] = points["position"] - eye
        out["dir"] = points["direction"]
        out["flux"] = points["power"]
        out["g"] = media.g[points["medium"]]
    return out


#: passes/surface_photons.glsl per-instance attributes (locations 0, 1, 2), tightly packed.
SURFACE_PHOTON_INSTANCE_DTYPE = np.dtype([
    ("position", np.float32, 3),  # photon minus eye, m (the subtraction in float64)
    ("normal", np.float32, 3),    # unit normal turned toward the photon's arrival side
    ("flux", np.float32, 3),      # incident flux Φ, W
])


def pack_surface_photons(photons: SurfacePhotonBatch, eye: np.ndarray) -> np.ndarray:
    """Instances (N,) of SURFACE_PHOTON_INSTANCE_DTYPE, eye-relative (float64, then float32)."""
    out = np.zeros(len(photons), SURFACE_PHOTON_INSTANCE_DTYPE)
    out["position"] = photons["position"] - np.asarray(eye, float)
    out["normal"] = photons["normal"]
    out["flux"] = photons["power"]
    return out


# ---------------------------------------------------------------------------------------------
# Block records shared with GLSL

STD140, STD430 = "std140", "std430"
# GLSL member type -> (base alignment, size, numpy format); a vec3 aligns like a vec4 but
# occupies 12 bytes, so a following scalar fills its fourth slot.
_GLSL_TYPES = {
    "float": (4, 4, np.float32),
    "int": (4, 4, np.int32),
    "vec3": (16, 12, (np.float32, 3)),
    "vec4": (16, 16, (np.float32, 4)),
}


def glsl_struct(members: list[tuple[str, str]], layout: str) -> np.dtype:
    """The numpy dtype of one element of an array of the GLSL struct `members` ((name, GLSL
    type) in declaration order) under `layout`: each member at the next multiple of its base
    alignment; the element size rounded up to the struct's alignment, which std140 raises
    to 16 bytes (a vec4) and std430 leaves at its largest member's."""
    names, formats, offsets = [], [], []
    offset, struct_align = 0, 4
    for name, glsl_type in members:
        align, size, fmt = _GLSL_TYPES[glsl_type]
        offset = -(-offset // align) * align
        names.append(name)
        formats.append(fmt)
        offsets.append(offset)
        offset += size
        struct_align = max(struct_align, align)
    if layout == STD140:
        struct_align = max(struct_align, 16)
    itemsize = -(-offset // struct_align) * struct_align
    return np.dtype({"names": names, "formats": formats, "offsets": offsets,
                     "itemsize": itemsize})


#: passes/surface_common.glsl TriangleRecord (SSBO TriangleBlock): the geometric normal and
#: the shading normals at the three corners (PreparedScene.vertex_normal).
TRIANGLE_RECORD_DTYPE = glsl_struct([
    ("normal", "vec3"), ("kind", "int"), ("albedo", "vec3"),
    ("normal_a", "vec3"), ("normal_b", "vec3"), ("normal_c", "vec3"),
], STD430)

#: passes/shadow_lookup.glsl LightRecord (uniform block LightBlock).
LIGHT_RECORD_DTYPE = glsl_struct([
    ("position", "vec3"), ("kind", "int"), ("direction", "vec3"), ("cos_max", "float"),
    ("intensity", "vec3"), ("aperture_radius", "float"), ("map_right", "vec3"),
    ("map_scale", "float"), ("map_up", "vec3"), ("texel_a", "float"), ("map_back", "vec3"),
    ("texel_b", "float"), ("map_mode", "int"), ("map_resolution", "int"),
], STD140)

#: passes/surface_media.glsl RegionRecord (uniform block RegionBlock).
REGION_RECORD_DTYPE = glsl_struct([
    ("lo", "vec3"), ("kind", "int"), ("hi", "vec3"), ("radius", "float"),
    ("sigma_t", "vec3"), ("plane_first", "int"), ("plane_count", "int"),
], STD140)

#: passes/surface_media.glsl planes[] (SSBO PlaneBlock): a vec4 (unit normal, offset).
PLANE_DTYPE = glsl_struct([("normal", "vec3"), ("offset", "float")], STD430)

# Bindings, units and codes of the surface passes (defines of their programs).
POSITION_LOCATION = 0
TRIANGLE_BINDING, PLANE_BINDING, VERTEX_BINDING = 0, 1, 2  # shader storage blocks
LIGHT_BINDING, REGION_BINDING = 0, 1  # uniform blocks
DISTANCE_UNIT, TRIANGLE_UNIT, CAMERA_DEPTH_UNIT, GRID_DEPTH_UNIT, SHADOW_UNIT = 0, 1, 2, 3, 4
# Light-space grid maps follow the shadow maps' units: LIGHT_DEPTH_UNIT = SHADOW_UNIT + lights.

MAX_LIGHTS = 8  # size of the light block and of the shadow sampler array
MAX_MEDIUM_REGIONS = 8  # size of the region block

MAP_PERSPECTIVE, MAP_CUBE, MAP_ORTHOGRAPHIC = 0, 1, 2
REGION_BOX, REGION_POLYTOPE = 0, 1
