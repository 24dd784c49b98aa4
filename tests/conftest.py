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


@pytest.fixture(scope="session")
def ray_session():
    """One local Ray instance for every cluster test (its start-up costs seconds), with a
    small object store: the tests move a few small images."""
    ray = pytest.importorskip("ray")
    ray.init(address="local", num_cpus=3, object_store_memory=100 * 2**20,
             include_dashboard=False, log_to_driver=False)
    yield ray
    ray.shutdown()
