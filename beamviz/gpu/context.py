"""GL context creation: the only module in beamviz that makes OpenGL contexts.

It owns four things (STYLE.md rules 1 and 2):

- ``probe()``: can this process get a headless OpenGL 4.5 context? It asks a child process,
  with a timeout, so a broken driver cannot hang the caller (or pytest), and caches the answer.
- ``create_headless()``: a standalone moderngl context, EGL first, then OSMesa.
- ``create_window()`` / ``destroy_window()``: a glfw window with a 4.5 core context and
  moderngl attached to it. Only this module imports glfw.
- ``expect_gpu()``: whether the environment promises a working context
  (``BEAMVIZ_EXPECT_LLVMPIPE=1`` in CI), which turns GPU-test skips into failures.

Every failure to get a context raises ``GpuUnavailable`` with a one-line message that says
what was tried, why it failed and that ``--backend cpu`` avoids the GPU altogether.

moderngl and glfw are imported lazily, so ``probe()`` can report "moderngl is not installed"
instead of this module failing to import.
"""

from __future__ import annotations

import ctypes
import json
import os
import signal
import subprocess
import sys
import threading
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import moderngl

__all__ = [
    "EXPECT_ENV_VAR",
    "HEADLESS_BACKENDS",
    "DisplayUnavailable",
    "GpuUnavailable",
    "create_headless",
    "create_window",
    "destroy_window",
    "expect_gpu",
    "format_unavailable",
    "probe",
    "renderer_info",
]

#: Set to "1" where a working GL 4.5 context is promised (CI on Mesa llvmpipe).
EXPECT_ENV_VAR = "BEAMVIZ_EXPECT_LLVMPIPE"

#: Headless backends in the order they are tried. glcontext >= 3 ships EGL only, so "osmesa"
#: normally fails with "Cannot find supported backend"; it is kept for builds that have it.
HEADLESS_BACKENDS: tuple[str, ...] = ("egl", "osmesa")

_CPU_HINT = "use --backend cpu to render without a GPU"
# Windows are the viewer's, and `beamviz view` has no --backend: point at the command that
# renders without one.
_WINDOW_HINT = "render headless with `beamviz render`, which needs no display"

# A few EGL error codes, so "eglCreateContext failed (0x3009)" says what it means.
_EGL_ERRORS = {
    "0x3001": "EGL_NOT_INITIALIZED: no usable EGL display/driver",
    "0x3003": "EGL_BAD_ALLOC",
    "0x3008": "EGL_BAD_DISPLAY",
    "0x3009": "EGL_BAD_MATCH: the driver does not offer the requested GL version/profile",
    "0x300C": "EGL_BAD_PARAMETER",
}

_PROBE_MARKER = "BEAMVIZ_PROBE "

# The child loads this very file by path rather than importing ``beamviz``: the probe must not
# depend on (or pay for) the CPU half's imports, and must work from any working directory.
_PROBE_CODE = (
    "import importlib.util, sys\n"
    "spec = importlib.util.spec_from_file_location('_beamviz_gpu_probe', sys.argv[1])\n"
    "mod = importlib.util.module_from_spec(spec)\n"
    "spec.loader.exec_module(mod)\n"
    "sys.exit(mod._probe_child(int(sys.argv[2])))\n"
)

_probe_lock = threading.Lock()
_probe_result: tuple[bool, str] | None = None

# Windows made by create_window, keyed by the GLFWwindow address, so destroy_window can release
# the attached moderngl context and terminate glfw after the last one.
_windows: dict[int, moderngl.Context] = {}


class GpuUnavailable(RuntimeError):  # noqa: N818 - the name says what the caller must handle
    """No OpenGL context of the required version could be created.

    The message is one line: what was tried, why each attempt failed, and a hint
    (``--backend cpu``).
    """


class DisplayUnavailable(GpuUnavailable):
    """A window was requested but there is no display to open it on."""


def expect_gpu() -> bool:
    """Return True when ``BEAMVIZ_EXPECT_LLVMPIPE=1``: a missing context is then an error."""
    return os.environ.get(EXPECT_ENV_VAR, "") == "1"


def _one_line(text: object) -> str:
    """Collapse an exception or message to a single line (for one-line error messages)."""
    line = " ".join(str(text).split())
    for code, meaning in _EGL_ERRORS.items():
        if code.lower() in line.lower():
            line = f"{line} [{meaning}]"
    return line or "unknown error"


def _gl_version_text(require: int) -> str:
    return f"OpenGL {require // 100}.{require % 100 // 10}"


def format_unavailable(require: int, attempts: Sequence[tuple[str, str]]) -> str:
    """Format the one-line ``GpuUnavailable`` message.

    Parameters
    ----------
    require
        GL version that was asked for, as moderngl writes it (450 = 4.5).
    attempts
        ``(what was tried, why it failed)`` pairs, in the order tried.

    Returns
    -------
    str
        For example ``"no headless OpenGL 4.5 context: egl failed (...); osmesa failed (...);
        use --backend cpu to render without a GPU"``, always without newlines.
    """
    tried = "; ".join(f"{_one_line(what)} failed ({_one_line(why)})" for what, why in attempts)
    tried = tried or "no backend was tried"
    return f"no headless {_gl_version_text(require)} context: {tried}; {_CPU_HINT}"


def renderer_info(ctx: moderngl.Context) -> str:
    """Describe the driver behind ``ctx``.

    Returns
    -------
    str
        ``GL_RENDERER`` then ``GL_VERSION``, e.g.
        ``"llvmpipe (LLVM 15.0.6, 256 bits) 4.5 (Core Profile) Mesa 22.3.6"``.
    """
    info = ctx.info
    return f"{info['GL_RENDERER']} {info['GL_VERSION']}"


def create_headless(
    require: int = 450, *, backends: Sequence[str] = HEADLESS_BACKENDS
) -> moderngl.Context:
    """Create a standalone (window-less) moderngl context.

    Parameters
    ----------
    require
        Minimum GL version (450 = OpenGL 4.5 core).
    backends
        glcontext backends to try, in order. The default tries EGL, then OSMesa.

    Returns
    -------
    moderngl.Context
        The first context that could be made.

    Raises
    ------
    GpuUnavailable
        When every backend failed; the message lists each failure on one line.
    """
    try:
        import moderngl
    except ImportError as exc:
        raise GpuUnavailable(format_unavailable(require, [("import moderngl", str(exc))])) from exc

    attempts: list[tuple[str, str]] = []
    for backend in backends:
        try:
            return moderngl.create_standalone_context(backend=backend, require=require)
        except Exception as exc:
            # glcontext raises bare Exception ("eglInitialize failed"), ValueError (unknown
            # backend) or moderngl.Error (version too low); all mean "try the next one".
            attempts.append((backend, str(exc)))
    raise GpuUnavailable(format_unavailable(require, attempts))


def _probe_child(require: int) -> int:
    """Body of the probe subprocess: make a context, print one marked JSON line."""
    try:
        ctx = create_headless(require)
    except GpuUnavailable as exc:
        print(_PROBE_MARKER + json.dumps({"ok": False, "reason": str(exc)}), flush=True)
        return 1
    report = {"ok": True, "reason": renderer_info(ctx), "error": ctx.error}
    ctx.release()
    print(_PROBE_MARKER + json.dumps(report), flush=True)
    return 0


def _kill_probe(proc: subprocess.Popen[str]) -> None:
    """Kill the probe child (and anything it spawned in its own session)."""
    try:
        if hasattr(os, "killpg"):
            os.killpg(proc.pid, signal.SIGKILL)
        else:
            proc.kill()
    except (ProcessLookupError, PermissionError):
        pass


def _run_probe(timeout: float, require: int) -> tuple[bool, str]:
    cmd = [sys.executable, "-c", _PROBE_CODE, str(Path(__file__).resolve()), str(require)]
    try:
        proc = subprocess.Popen(
            cmd,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            stdin=subprocess.DEVNULL,
            text=True,
            # Own session: on timeout the whole group is killed, and a driver that forks
            # helpers cannot keep our pipes open.
            start_new_session=hasattr(os, "killpg"),
        )
    except OSError as exc:
        return False, f"could not start the GPU probe subprocess: {_one_line(exc)}"
    try:
        stdout, stderr = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        _kill_probe(proc)
        try:
            proc.communicate(timeout=5.0)
        except subprocess.TimeoutExpired:
            pass  # Stuck in the driver even after SIGKILL; do not wait for it.
        return False, (
            f"GPU probe timed out after {timeout:g} s creating a headless "
            f"{_gl_version_text(require)} context (hung driver?); {_CPU_HINT}"
        )

    for line in reversed(stdout.splitlines()):
        if line.startswith(_PROBE_MARKER):
            report: dict[str, Any] = json.loads(line[len(_PROBE_MARKER) :])
            reason = _one_line(report.get("reason", ""))
            if report.get("ok") and report.get("error", "GL_NO_ERROR") != "GL_NO_ERROR":
                return False, f"probe context reported {report['error']}: {reason}"
            return bool(report.get("ok")), reason
    # No report: the child crashed (segfault in the driver, import error, ...).
    tail = _one_line(stderr.strip().splitlines()[-1]) if stderr.strip() else "no output"
    return False, f"GPU probe subprocess exited with code {proc.returncode}: {tail}; {_CPU_HINT}"


def probe(timeout: float = 20.0, *, require: int = 450, refresh: bool = False) -> tuple[bool, str]:
    """Check, in a subprocess, whether a headless GL context can be created.

    The answer is cached for the life of the process (the first call's ``require`` wins
    unless ``refresh`` is given).

    Parameters
    ----------
    timeout
        Seconds to wait for the child before killing it and reporting a hang.
    require
        GL version to ask for (450 = 4.5).
    refresh
        Ignore the cached answer and probe again.

    Returns
    -------
    tuple[bool, str]
        ``(available, reason)``. When available, ``reason`` is the renderer string (see
        ``renderer_info``); otherwise it is a one-line explanation.
    """
    global _probe_result
    with _probe_lock:
        if _probe_result is None or refresh:
            _probe_result = _run_probe(timeout, require)
        return _probe_result


def _window_key(window: Any) -> int:
    return int(ctypes.cast(window, ctypes.c_void_p).value or 0)


def _display_problem() -> str | None:
    """Say why no window can be opened, before glfw prints something cryptic."""
    if sys.platform.startswith("linux") and not (
        os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
    ):
        return (
            "cannot open a window: $DISPLAY is unset (no X server); start a virtual one with "
            "`Xvfb :99 -screen 0 1280x720x24 &` and `export DISPLAY=:99` (or run under "
            f"`xvfb-run -a`), or {_WINDOW_HINT}"
        )
    return None


def create_window(
    width: int, height: int, title: str, *, visible: bool = True
) -> tuple[Any, moderngl.Context]:
    """Open a glfw window with an OpenGL 4.5 core context and attach moderngl to it.

    Parameters
    ----------
    width, height
        Window size in screen coordinates.
    title
        Window title.
    visible
        False keeps the window hidden (tests, offscreen work that still needs a window).

    Returns
    -------
    tuple
        ``(window, ctx)``: the glfw window handle (current on this thread) and the moderngl
        context attached to it. Release both with ``destroy_window(window)``.

    Raises
    ------
    DisplayUnavailable
        No display ($DISPLAY unset) or glfw could not initialise.
    GpuUnavailable
        The window or its 4.5 context could not be created.
    """
    problem = _display_problem()
    if problem is not None:
        raise DisplayUnavailable(problem)
    try:
        import glfw
        import moderngl
    except ImportError as exc:
        raise GpuUnavailable(f"cannot open a window: {_one_line(exc)}; {_WINDOW_HINT}") from exc

    errors: list[str] = []

    def collect(code: int, description: bytes | str) -> None:
        text = (
            description.decode(errors="replace") if isinstance(description, bytes) else description
        )
        errors.append(f"GLFW error {code:#x}: {text}")

    def why() -> str:
        return _one_line("; ".join(errors) or "no GLFW error reported")

    # Collect GLFW's errors ourselves, so they end up in the one-line message rather than
    # as warnings (pyGLFW's default) that the user has to connect to the failure.
    glfw.set_error_callback(collect)
    try:
        if not _windows and not glfw.init():
            raise DisplayUnavailable(
                f"cannot open a window: glfw.init() failed ({why()}); {_WINDOW_HINT}"
            )
        glfw.default_window_hints()
        glfw.window_hint(glfw.CONTEXT_VERSION_MAJOR, 4)
        glfw.window_hint(glfw.CONTEXT_VERSION_MINOR, 5)
        glfw.window_hint(glfw.OPENGL_PROFILE, glfw.OPENGL_CORE_PROFILE)
        glfw.window_hint(glfw.OPENGL_FORWARD_COMPAT, True)
        glfw.window_hint(glfw.VISIBLE, bool(visible))
        window = glfw.create_window(int(width), int(height), title, None, None)
        if not window:
            if not _windows:
                glfw.terminate()
            raise GpuUnavailable(
                f"cannot open a {width}x{height} window with an OpenGL 4.5 core context "
                f"({why()}); {_WINDOW_HINT}"
            )
        glfw.make_context_current(window)
        try:
            ctx = moderngl.create_context(require=450)
        except Exception as exc:
            glfw.destroy_window(window)
            if not _windows:
                glfw.terminate()
            raise GpuUnavailable(
                f"window opened but moderngl could not attach to its context "
                f"({_one_line(exc)}); {_WINDOW_HINT}"
            ) from exc
    finally:
        glfw.set_error_callback(None)
    _windows[_window_key(window)] = ctx
    return window, ctx


def destroy_window(window: Any) -> None:
    """Release the moderngl context of ``window``, destroy it, and end glfw after the last one.

    Parameters
    ----------
    window
        A handle returned by ``create_window``. Unknown handles are destroyed too.
    """
    import glfw

    ctx = _windows.pop(_window_key(window), None)
    if ctx is not None:
        # moderngl frees GL objects through the current context, so make it current first.
        glfw.make_context_current(window)
        ctx.release()
    glfw.make_context_current(None)
    glfw.destroy_window(window)
    if not _windows:
        glfw.terminate()
