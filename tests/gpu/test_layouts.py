"""Python is the single source of truth for the instance vertex layouts (beams, photon
points, surface photons): the attribute list is derived from each dtype, and the locations
the shaders declare come from the same dtype as defines; the driver's view must agree."""

from __future__ import annotations

import pytest

from beamviz.gpu.layouts import (
    BEAM_INSTANCE_DTYPE,
    POINT_INSTANCE_DTYPE,
    SURFACE_PHOTON_INSTANCE_DTYPE,
    attribute_locations,
    instance_attributes,
)
from beamviz.gpu.passes.beams import COVER_DEFINES
from beamviz.gpu.shaders import ShaderLibrary

LAYOUTS = {
    "beams": (BEAM_INSTANCE_DTYPE, "passes/beams.glsl", {**COVER_DEFINES, "GRID_MEDIA": None}),
    "points": (POINT_INSTANCE_DTYPE, "passes/points.glsl", {}),
    "surface photons": (SURFACE_PHOTON_INSTANCE_DTYPE, "passes/surface_photons.glsl",
                        {"TRIANGLE_BINDING": 0, "DISTANCE_UNIT": 0, "TRIANGLE_UNIT": 1,
                         "KIND_DIFFUSE": 0}),
}


@pytest.mark.parametrize("layout", list(LAYOUTS))
def test_attribute_list_covers_the_dtype(layout):
    dtype = LAYOUTS[layout][0]
    attributes = instance_attributes(dtype)
    assert dtype.itemsize == 4 * sum(n for _, n in attributes)  # tightly packed float32
    for (name, floats), field in zip(attributes, dtype.names, strict=True):
        assert name == f"in_{field}"
        shape = dtype[field].shape
        assert (shape[0] if shape else 1) == floats


@pytest.mark.parametrize("layout", list(LAYOUTS))
def test_shader_locations_follow_the_dtype(gpu_ctx, layout):
    dtype, shader, defines = LAYOUTS[layout]
    program = ShaderLibrary().program(gpu_ctx, shader, {**defines,
                                                        **attribute_locations(dtype)})
    for location, (name, floats) in enumerate(instance_attributes(dtype)):
        attribute = program[name]
        assert attribute.location == location, name
        assert attribute.dimension == floats, name
