"""GPU data layouts, with Python as their single source of truth (STYLE.md rule 4).

`BEAM_INSTANCE_DTYPE` is the per-instance vertex format of passes/beams.glsl and
`POINT_INSTANCE_DTYPE` that of passes/points.glsl; each one's field order is the attribute
location order. Every eye-relative quantity is formed in float64 on the CPU and only then
rounded to float32, so precision holds far from the origin (theory.md §6).
"""

from __future__ import annotations

import numpy as np

from beamviz.beams import BeamBatch, PointBatch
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
])

# Attribute names, in location order, with their float counts (per instance).
BEAM_INSTANCE_ATTRIBUTES = (("in_start", 3), ("in_dir", 3), ("in_length", 1), ("in_m", 3),
                            ("in_b", 1), ("in_flux", 3), ("in_sigma_t", 3), ("in_g", 1),
                            ("in_grid", 1))


POINT_INSTANCE_DTYPE = np.dtype([
    ("position", np.float32, 3),  # location 0: photon position - eye, m
    ("dir", np.float32, 3),       # location 1: unit travel direction ω_i
    ("flux", np.float32, 3),      # location 2: Φ_i, W (σs/σt already folded in, theory.md §1)
    ("g", np.float32),            # location 3: HG asymmetry of the photon's medium
])

POINT_INSTANCE_ATTRIBUTES = (("in_position", 3), ("in_dir", 3), ("in_flux", 3), ("in_g", 1))


def instance_vertex_content(program, buffer, attributes) -> tuple:
    """The (buffer, format, *names) tuple of moderngl.vertex_array for per-instance records
    whose attributes are `attributes` ((name, float count) in location order).

    Attributes a program variant does not use (the compiler drops them) are skipped as
    padding, so every variant reads the same buffer layout.
    """
    formats, names = [], []
    for name, floats in attributes:
        if name in program:
            formats.append(f"{floats}f")
            names.append(name)
        else:
            formats.append(f"{4 * floats}x")
    return (buffer, " ".join(formats) + " /i", *names)


def beam_vertex_content(program, buffer) -> tuple:
    """`instance_vertex_content` of the beam instances (BEAM_INSTANCE_DTYPE)."""
    return instance_vertex_content(program, buffer, BEAM_INSTANCE_ATTRIBUTES)


def point_vertex_content(program, buffer) -> tuple:
    """`instance_vertex_content` of the photon point instances (POINT_INSTANCE_DTYPE)."""
    return instance_vertex_content(program, buffer, POINT_INSTANCE_ATTRIBUTES)


def pack_beams(beams: BeamBatch, eye: np.ndarray, media: MediaTable) -> np.ndarray:
    """Beam instances (B,) of BEAM_INSTANCE_DTYPE for a camera at `eye` (float64)."""
    out = np.zeros(len(beams), BEAM_INSTANCE_DTYPE)
    # Values below float32's range (a 1e-300 m beam, the power left after σt·ℓ ~ 1e3)
    # flush to zero on the cast, which is what they contribute anyway.
    with np.errstate(under="ignore"):
        _pack(out, beams, eye, media)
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
