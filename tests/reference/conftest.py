"""Fixtures of the reference tier: comparisons with an independent renderer (Mitsuba 3) and
with analytic references over many passes.

- ``mi`` (session): Mitsuba 3 with the ``scalar_rgb`` variant. Without Mitsuba the tests that
  ask for it are skipped with the reason, unless ``BEAMVIZ_EXPECT_LLVMPIPE=1`` (CI, which
  installs the reference extra), where they fail instead.
- ``make_backend``: ``make_backend(prepared)`` gives the GPU backend on the session's
  headless context when one exists (much faster over many passes), else the CPU reference.
  The two agree to float32 rounding (tests/gpu), so every tolerance here holds for either.
  Under ``BEAMVIZ_EXPECT_LLVMPIPE=1`` a missing context fails instead.
- Every test collected under this folder is marked ``reference``.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

HERE = Path(__file__).resolve().parent
EXPECT_ENV_VAR = "BEAMVIZ_EXPECT_LLVMPIPE"


def _expected() -> bool:
    return os.environ.get(EXPECT_ENV_VAR, "") == "1"


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line("markers", "reference: compares with Mitsuba 3 or an analytic "
                                       "reference over many passes (tests/reference)")


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    for item in items:
        if item.path.is_relative_to(HERE):
            item.add_marker(pytest.mark.reference)


@pytest.fixture(scope="session")
def mi() -> Any:
    """Mitsuba 3, variant scalar_rgb (skip without it; fail under CI)."""
    try:
        import mitsuba  # noqa: F401
    except ImportError as err:
        reason = f"Mitsuba 3 is not installed ({err}); pip install 'beamviz[reference]'"
        if _expected():
            pytest.fail(f"{EXPECT_ENV_VAR}=1 but {reason}")
        pytest.skip(reason)
    from beamviz.accuracy.reference import import_mitsuba

    return import_mitsuba("scalar_rgb")


@pytest.fixture(scope="session")
def _gl_context() -> Iterator[Any]:
    try:
        from beamviz.gpu.context import create_headless, probe
    except ImportError as err:  # moderngl missing: the CPU backend still works
        available, reason = False, str(err)
    else:
        available, reason = probe()
    if not available:
        if _expected():
            pytest.fail(f"{EXPECT_ENV_VAR}=1 but no GL 4.5 context: {reason}")
        yield None
        return
    ctx = create_headless()
    yield ctx
    ctx.release()


@pytest.fixture
def make_backend(_gl_context: Any) -> Callable[[Any], Any]:
    """``make_backend(prepared)``: GPU backend on the shared context, or the CPU reference."""
    from beamviz.render_cpu import CpuBackend

    def make(prepared: Any) -> Any:
        if _gl_context is None:
            return CpuBackend(prepared)
        from beamviz.render_gpu import GpuBackend

        return GpuBackend(prepared, ctx=_gl_context)

    yield make
    if _gl_context is not None:
        error = _gl_context.error
        assert error == "GL_NO_ERROR", f"the test left a GL error: {error}"
