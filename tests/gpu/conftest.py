"""Fixtures of the GPU test tier: one headless GL 4.5 context, checked around every test.

This conftest owns the ``tests/gpu`` tier (STYLE.md rules 2 and 15):

- ``gl_ctx`` (session): probes for a context in a subprocess first, so a broken driver cannot
  hang pytest. Without one the tier is skipped with the probe's reason, unless
  ``BEAMVIZ_EXPECT_LLVMPIPE=1`` (CI), where it fails instead.
- ``gpu_ctx`` (function): the session context, with ``ctx.error`` checked before and after the
  test, blend/depth/cull state reset and framebuffer 0 (``parking_fbo``) bound afterwards.
- ``glsl_lib`` (session): a ShaderLibrary over a temporary root holding a copy of
  ``shaders/common`` and the test programs of ``tests/gpu/glsl`` (test GLSL lives in files).
- ``run_probe``: renders one of those programs over a small RGBA32F target, one texel per case.
- Every test collected under this folder is marked ``gpu``.
"""

from __future__ import annotations

import shutil
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path

import moderngl
import numpy as np
import pytest

from beamviz.gpu.context import create_headless, expect_gpu, probe
from beamviz.gpu.shaders import DefineValue, ShaderLibrary, shader_root

HERE = Path(__file__).resolve().parent
TEST_GLSL = HERE / "glsl"

ProbeRunner = Callable[..., np.ndarray]


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    # This hook sees the whole session's items, so mark only the ones under this folder.
    for item in items:
        if item.path.is_relative_to(HERE):
            item.add_marker(pytest.mark.gpu)


@pytest.fixture(autouse=True)
def _numpy_raises() -> Iterator[None]:
    # STYLE.md rule 11: floating-point trouble in numpy is an error; a test that expects it
    # opens a local np.errstate. (The root conftest may set this too; this keeps the tier
    # strict on its own.)
    with np.errstate(all="raise"):
        yield


@pytest.fixture(scope="session")
def gl_ctx() -> Iterator[moderngl.Context]:
    """The session's headless OpenGL 4.5 context (skip, or fail under CI, without one)."""
    available, reason = probe()
    if not available:
        if expect_gpu():
            pytest.fail(f"BEAMVIZ_EXPECT_LLVMPIPE=1 but no GL 4.5 context: {reason}")
        pytest.skip(reason)
    ctx = create_headless()
    yield ctx
    ctx.release()


@pytest.fixture(scope="session")
def parking_fbo(gl_ctx: moderngl.Context) -> moderngl.Framebuffer:
    """Framebuffer 0 (no attachments on a surfaceless context), bound between uses.

    moderngl remembers the last bound framebuffer and rebinds it when it makes a new one; if
    that one was released meanwhile, the new ``ctx.framebuffer()`` raises
    GL_INVALID_OPERATION. Binding this before releasing a target avoids that.
    """
    return gl_ctx.detect_framebuffer(0)


@pytest.fixture
def gpu_ctx(
    gl_ctx: moderngl.Context, parking_fbo: moderngl.Framebuffer
) -> Iterator[moderngl.Context]:
    """The session context, clean on entry and checked for GL errors on exit."""
    before = gl_ctx.error
    if before != "GL_NO_ERROR":
        pytest.fail(f"GL error pending before the test (left by an earlier one): {before}")
    yield gl_ctx
    after = gl_ctx.error
    gl_ctx.disable(moderngl.BLEND | moderngl.DEPTH_TEST | moderngl.CULL_FACE)
    parking_fbo.use()
    gl_ctx.gc()
    if after != "GL_NO_ERROR":
        pytest.fail(f"the test left a GL error: {after}")


@pytest.fixture(scope="session")
def glsl_root(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A shader root with ``common/`` from the library and ``test/`` from tests/gpu/glsl."""
    root = tmp_path_factory.mktemp("shader_root")
    shutil.copytree(shader_root() / "common", root / "common")
    shutil.copytree(TEST_GLSL / "test", root / "test")
    return root


@pytest.fixture(scope="session")
def glsl_lib(glsl_root: Path) -> ShaderLibrary:
    return ShaderLibrary(glsl_root)


def _texture(ctx: moderngl.Context, data: np.ndarray) -> moderngl.Texture:
    """Upload ``data`` (float, shape (H, W, 4)) as an RGBA32F texture read with texelFetch."""
    height, width, _ = data.shape
    tex = ctx.texture((width, height), 4, np.ascontiguousarray(data, np.float32), dtype="f4")
    tex.filter = (moderngl.NEAREST, moderngl.NEAREST)
    return tex


@pytest.fixture
def run_probe(
    gpu_ctx: moderngl.Context, glsl_lib: ShaderLibrary, parking_fbo: moderngl.Framebuffer
) -> ProbeRunner:
    """Return ``run(name, inputs, uniforms=None, defines=None, lib=None) -> (H, W, 4) f4``.

    ``inputs`` maps sampler uniform names to float arrays of shape (H, W, 4) (or (N, 4), read
    as one row); every array must have the same shape, which is also the output's. The
    program draws a full-screen triangle into an RGBA32F target, so texel (x, y) of the output
    holds the fragment's result for texel (x, y) of every input.
    """

    def run(
        name: str,
        inputs: Mapping[str, np.ndarray] | None = None,
        uniforms: Mapping[str, float] | None = None,
        defines: Mapping[str, DefineValue] | None = None,
        *,
        size: tuple[int, int] | None = None,
        lib: ShaderLibrary | None = None,
    ) -> np.ndarray:
        prog = (lib or glsl_lib).program(gpu_ctx, name, defines)
        arrays = {k: (v[None] if v.ndim == 2 else v) for k, v in (inputs or {}).items()}
        shapes = {a.shape for a in arrays.values()}
        if size is None:
            assert len(shapes) == 1, f"inputs differ in shape: {shapes}"
            height, width, _ = shapes.pop()
        else:
            width, height = size
        textures = []
        for unit, (uniform, array) in enumerate(arrays.items()):
            tex = _texture(gpu_ctx, array)
            tex.use(location=unit)
            prog[uniform] = unit
            textures.append(tex)
        for uniform, value in (uniforms or {}).items():
            prog[uniform] = value
        target = gpu_ctx.texture((width, height), 4, dtype="f4")
        fbo = gpu_ctx.framebuffer(color_attachments=[target])
        vao = gpu_ctx.vertex_array(prog, [])
        try:
            fbo.use()
            fbo.clear(0.0, 0.0, 0.0, 0.0)
            vao.render(moderngl.TRIANGLES, vertices=3)
            out = np.frombuffer(fbo.read(components=4, dtype="f4"), np.float32)
        finally:
            parking_fbo.use()
            for obj in (vao, fbo, target, *textures):
                obj.release()
        return out.reshape(height, width, 4).copy()

    return run
