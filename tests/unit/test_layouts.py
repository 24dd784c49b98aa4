"""`glsl_struct` lays records out as GLSL's std140 / std430 rules do (OpenGL 4.5 §7.6.2.2),
checked against layouts worked out by hand from the rules."""

from __future__ import annotations

import numpy as np
import pytest

from beamviz.gpu.layouts import (
    LIGHT_RECORD_DTYPE,
    PLANE_DTYPE,
    REGION_RECORD_DTYPE,
    STD140,
    STD430,
    TRIANGLE_RECORD_DTYPE,
    glsl_struct,
)


def offsets(dtype: np.dtype) -> list[int]:
    return [dtype.fields[name][1] for name in dtype.names]


@pytest.mark.parametrize(("members", "layout", "expected", "size"), [
    # A scalar after a vec3 fills its fourth slot; the next vec3 starts a new 16 bytes.
    ([("a", "vec3"), ("b", "float"), ("c", "vec3")], STD140, [0, 12, 16], 32),
    # Two scalars then a vec3: the vec3 waits for the next 16-byte boundary.
    ([("a", "float"), ("b", "int"), ("c", "vec3")], STD430, [0, 4, 16], 32),
    # An array element of scalars: std140 rounds the struct up to a vec4, std430 does not.
    ([("a", "float"), ("b", "int")], STD140, [0, 4], 16),
    ([("a", "float"), ("b", "int")], STD430, [0, 4], 8),
    ([("a", "vec4"), ("b", "float")], STD430, [0, 16], 32),
])
def test_rules(members, layout, expected, size) -> None:
    dtype = glsl_struct(members, layout)
    assert offsets(dtype) == expected and dtype.itemsize == size


def test_the_surface_records_keep_the_layout_their_shaders_declare() -> None:
    assert offsets(TRIANGLE_RECORD_DTYPE) == [0, 12, 16, 32, 48, 64]
    assert TRIANGLE_RECORD_DTYPE.itemsize == 80
    assert offsets(LIGHT_RECORD_DTYPE) == [0, 12, 16, 28, 32, 44, 48, 60, 64, 76, 80, 92, 96,
                                           100]
    assert LIGHT_RECORD_DTYPE.itemsize == 112
    assert offsets(REGION_RECORD_DTYPE) == [0, 12, 16, 28, 32, 44, 48]
    assert REGION_RECORD_DTYPE.itemsize == 64
    assert offsets(PLANE_DTYPE) == [0, 12] and PLANE_DTYPE.itemsize == 16
