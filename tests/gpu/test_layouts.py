"""Python is the single source of truth for the beam vertex layout: the dtype, the attribute
list and the shader's locations must agree."""

from __future__ import annotations

from beamviz.gpu.layouts import BEAM_INSTANCE_ATTRIBUTES, BEAM_INSTANCE_DTYPE
from beamviz.gpu.shaders import ShaderLibrary


def test_dtype_matches_attribute_list():
    assert BEAM_INSTANCE_DTYPE.itemsize == 4 * sum(n for _, n in BEAM_INSTANCE_ATTRIBUTES)
    for (name, floats), field in zip(BEAM_INSTANCE_ATTRIBUTES, BEAM_INSTANCE_DTYPE.names,
                                     strict=True):
        assert name == f"in_{field}"
        shape = BEAM_INSTANCE_DTYPE[field].shape
        assert (shape[0] if shape else 1) == floats


def test_shader_locations_follow_the_attribute_order(gpu_ctx):
    program = ShaderLibrary().program(gpu_ctx, "passes/beams.glsl", {"GRID_MEDIA": None})
    for location, (name, floats) in enumerate(BEAM_INSTANCE_ATTRIBUTES):
        attribute = program[name]
        assert attribute.location == location, name
        assert attribute.dimension == floats, name
