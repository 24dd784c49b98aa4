"""Root test configuration: numpy floating-point errors raise everywhere (STYLE.md rule 11).

A test that tolerates an overflow or a 0/0 opens a local ``np.errstate``.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest


@pytest.fixture(autouse=True)
def numpy_raises() -> Iterator[None]:
    with np.errstate(all="raise"):
        yield


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption("--regenerate-goldens", action="store_true",
                     help="rewrite tests/golden/*.exr from the current renderer "
                          "(only on the reference driver, Mesa llvmpipe)")
