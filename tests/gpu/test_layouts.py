"""Python is the single source of truth for the instance vertex layouts (beams and photon
points): each dtype, its attribute list and its shader's locations must agree."""

from __future__ import annotations

import pytest

from beamviz.gpu.layouts import (
    BEAM_INSTANCE_ATTRIBUTES,
    BEAM_INSTANCE_DTYPE,
    POINT_INSTANCE_ATTRIBUTES,
    POINT_INSTANCE_DTYPE,
)
from beamviz.gpu.passes.beams import COVER_DEFINES
from beamviz.gpu.shaders import ShaderLibrary

LAYOUTS = {
    "beams": (BEAM_INSTANCE_DTYPE, BEAM_INSTANCE_ATTRIBUTES, "passes/beams.glsl",
              {**COVER_DEFINES, "GRID_MEDIA": None}),
    "points": (POINT_INSTANCE_DTYPE, POINT_INSTANCE_ATTRIBUTES, "passes/points.glsl", {}),
}


@pytest.mark.parametrize("layout", list(LAYOUTS))
def test_dtype_matches_attribute_list(layout):
    dtype, attributes, _, _ = LAYOUTS[layout]
    assert dtype.itemsize == 4 * sum(n for _, n in attributes)
    for (name, floats), field in zip(attributes, dtype.names, strict=True):
        assert name == f"in_{field}"
        shape = dtype[field].shape
        assert (shape[0] if shape else 1) == floats


@pytest.mark.parametrize("layout", list(LAYOUTS))
def test_shader_locations_follow_the_attribute_order(gpu_ctx, layout):
    _, attributes, shader, defines = LAYOUTS[layout]
    program = ShaderLibrary().program(gpu_ctx, shader, defines)
    for location, (name, floats) in enumerate(attributes):
        attribute = program[name]
        assert attribute.location == location, name
        assert attribute.dimension == floats, name
