"""Tests of beamviz.gpu.context: probing, headless and windowed context creation."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import moderngl
import pytest

from beamviz.gpu import context
from beamviz.gpu.context import (
    DisplayUnavailable,
    GpuUnavailable,
    create_headless,
    create_window,
    expect_gpu,
    format_unavailable,
    probe,
    renderer_info,
)


def test_headless_context_is_gl45_and_reports_renderer(gpu_ctx: moderngl.Context) -> None:
    assert gpu_ctx.version_code >= 450
    info = renderer_info(gpu_ctx)
    assert gpu_ctx.info["GL_RENDERER"] in info
    assert gpu_ctx.info["GL_VERSION"] in info
    assert info.split()[0]  # Something printable to put in logs and test reports.
    if expect_gpu():
        # CI promises the reference driver; anything else would invalidate golden images.
        assert "llvmpipe" in info


def test_probe_is_available_with_a_reason(gl_ctx: moderngl.Context) -> None:
    available, reason = probe()
    assert available is True
    assert reason.strip()
    assert "\n" not in reason
    assert gl_ctx.info["GL_RENDERER"] in reason


def test_probe_is_cached_per_process(gl_ctx: moderngl.Context) -> None:
    assert probe() is probe()


def test_probe_timeout_is_reported_not_raised() -> None:
    # 1 ms is far less than a Python start-up, so the child is always killed.
    available, reason = context._run_probe(timeout=0.001, require=450)
    assert available is False
    assert "timed out" in reason
    assert "--backend cpu" in reason


def test_unavailable_message_is_one_line_from_bogus_backends() -> None:
    with pytest.raises(GpuUnavailable) as info:
        create_headless(backends=("bogus", "osmesa"))
    message = str(info.value)
    assert "\n" not in message
    assert "bogus" in message
    assert "osmesa" in message
    assert "--backend cpu" in message


def test_format_unavailable_collapses_multiline_reasons() -> None:
    message = format_unavailable(450, [("egl", "eglInitialize failed\n  (0x3001)\n"), ("x", "")])
    assert "\n" not in message
    assert message.startswith("no headless OpenGL 4.5 context: egl failed (eglInitialize")
    assert "EGL_NOT_INITIALIZED" in message


def test_expect_gpu_reads_the_env_var(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(context.EXPECT_ENV_VAR, "1")
    assert expect_gpu()
    monkeypatch.setenv(context.EXPECT_ENV_VAR, "0")
    assert not expect_gpu()
    monkeypatch.delenv(context.EXPECT_ENV_VAR)
    assert not expect_gpu()


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="$DISPLAY check is Linux-only")
def test_window_without_display_says_so(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    with pytest.raises(DisplayUnavailable) as info:
        create_window(64, 64, "no display")
    message = str(info.value)
    assert "$DISPLAY is unset" in message
    assert "Xvfb" in message
    assert "--backend" not in message  # the viewer, which needs the window, has no such flag
    assert "beamviz render" in message
    assert "\n" not in message


@pytest.mark.skipif(
    not os.environ.get("DISPLAY"), reason="no $DISPLAY; run under xvfb-run to test create_window"
)
def test_window_context_is_gl45() -> None:
    # In a child process: glfw would otherwise make its context current on this thread,
    # under the session's EGL context that the other tests use.
    code = (
        "from beamviz.gpu.context import create_window, destroy_window, renderer_info\n"
        "window, ctx = create_window(64, 48, 'beamviz test', visible=False)\n"
        "print(ctx.version_code, renderer_info(ctx), sep='|')\n"
        "destroy_window(window)\n"
    )
    repo = Path(context.__file__).resolve().parents[2]
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(repo), os.environ.get("PYTHONPATH", "")]),
    }
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=60, env=env
    )
    assert done.returncode == 0, done.stderr
    version, info = done.stdout.strip().splitlines()[-1].split("|", 1)
    assert int(version) >= 450
    assert info.strip()


def test_window_on_a_display_that_is_not_there_says_so(monkeypatch: pytest.MonkeyPatch) -> None:
    import glfw

    if context._windows:
        pytest.skip("a window is open in this process, so glfw is initialised already")
    monkeypatch.setenv("DISPLAY", ":9876")  # no X server there
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    try:
        with pytest.raises(DisplayUnavailable) as info:
            create_window(64, 64, "no server")
    finally:
        glfw.terminate()
    message = str(info.value)
    assert "glfw.init() failed" in message
    assert "--backend" not in message and "beamviz render" in message  # as without $DISPLAY
    assert "\n" not in message
