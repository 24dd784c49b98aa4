"""The GLSL shader library: loads ``.glsl`` files and builds moderngl programs from them.

It owns everything between a file under ``shaders/`` and a linked ``moderngl.Program``
(STYLE.md rule 3):

- **Where shaders live** (``shader_root``): the repository's top-level ``shaders/`` in a
  checkout, else the copy packaged at ``beamviz/_shaders``.
- **Includes**: ``#include "common/math.glsl"`` resolves relative to the root, with a depth
  limit and a cycle check whose error names every file in the cycle. Every included file is
  wrapped in a generated ``#ifndef`` guard, so it is compiled once per program even when it is
  reached along several paths or from inside different stage guards.
- **Single-file programs**: one file holds every stage behind ``#if defined VERTEX_SHADER`` /
  ``FRAGMENT_SHADER`` / ``GEOMETRY_SHADER`` (...). For each stage the library prepends
  ``#version 450 core``, ``#define <STAGE>_SHADER`` and the caller's ``#define``\\ s. Files
  must not write ``#version`` themselves.
- **Shared constants**: every program gets ``beamviz.numerics.GLSL_DEFINES`` (the thresholds
  the CPU code uses too) before the caller's defines, which may override them.
- **Defines from Python**: ints, floats (always written with a decimal point or exponent, so
  GLSL types them as float), bools (0/1), strings (verbatim) and None (a bare flag).
- **Error mapping**: ``#line`` directives number the lines so that a driver message such as
  Mesa's ``0:20012(5)`` or NVIDIA's ``0(20012)`` maps back to the file, line and include chain;
  a failed compile or link raises ``ShaderError`` with those locations.
- **Caching**: one program per (context, file, defines, varyings).

Line numbering
--------------
File number K (0 = the generated preamble, 1 = the program's file, 2... = includes in the
order met) has its line N written as ``#line K*LINE_STRIDE+N K``. The line number alone
identifies the file because Mesa (22.3, llvmpipe: the reference driver) reports source
string 0 for many errors whatever ``#line`` said, while it always reports the line number
correctly. The source-string number is still written for drivers that do report it.
A ``#line`` also follows every ``#if``/``#ifdef``/``#ifndef``/``#elif``/``#else``/``#endif``,
because a ``#line`` inside a group that the preprocessor skips (an include inside another
stage's guard) is ignored, and the numbering must recover when the group ends.
``__LINE__`` therefore expands to the encoded number.

Limits: ``#include`` is recognised on any line that starts with it, even inside a ``/* */``
comment; backslash line continuations are not understood; every include is expanded in full
each time it is met (the guard discards repeats), so the text grows with the number of include
paths, which is harmless for a library the size of ``shaders/common``.
"""

from __future__ import annotations

import math
import numbers
import re
import weakref
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath
from typing import TYPE_CHECKING, TypeAlias

import numpy as np

from beamviz.numerics import GLSL_DEFINES
from beamviz.resources import data_folder

if TYPE_CHECKING:
    import moderngl

__all__ = [
    "GLSL_VERSION",
    "LINE_STRIDE",
    "STAGES",
    "DefineValue",
    "ShaderDiagnostic",
    "ShaderError",
    "ShaderLibrary",
    "ShaderSource",
    "SourceMap",
    "format_define",
    "shader_root",
]

#: Written first in every stage.
GLSL_VERSION = "450 core"

#: Lines reserved per file in the ``#line`` numbering (so a file may have at most
#: LINE_STRIDE - 1 lines).
LINE_STRIDE = 10_000

#: Stage macros, in pipeline order, with the moderngl keyword each is passed as.
STAGES: dict[str, str] = {
    "VERTEX_SHADER": "vertex_shader",
    "TESS_CONTROL_SHADER": "tess_control_shader",
    "TESS_EVALUATION_SHADER": "tess_evaluation_shader",
    "GEOMETRY_SHADER": "geometry_shader",
    "FRAGMENT_SHADER": "fragment_shader",
    "COMPUTE_SHADER": "compute_shader",
}

DefineValue: TypeAlias = bool | int | float | str | None

_PREAMBLE = "<preamble>"
_INCLUDE_RE = re.compile(r'^\s*#\s*include\s+(?:"(?P<quoted>[^"]*)"|(?P<other>.*?))\s*$')
_VERSION_RE = re.compile(r"^\s*#\s*version\b")
_CONDITIONAL_RE = re.compile(r"^\s*#\s*(?:if|ifdef|ifndef|elif|else|endif)\b")
_STAGE_RE = re.compile(r"\b(" + "|".join(STAGES) + r")\b")
_COMMENT_RE = re.compile(r"//[^\n]*|/\*.*?\*/", re.DOTALL)
_IDENT_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
# Driver log locations: Mesa "0:12(5): error", AMD/Intel "ERROR: 0:12: ...", NVIDIA
# "0(12) : error C0000: ...".
_LOCATION_RE = re.compile(
    r"^\s*(?:(?:ERROR|WARNING):\s*)?(?P<src>\d+)"
    r"(?::(?P<line>\d+)(?:\((?P<col>\d+)\))?|\((?P<nvline>\d+)\))"
    r"\s*:?\s*(?P<msg>.*)$"
)
_LOG_STAGE_RE = re.compile(r"^(" + "|".join(v for v in STAGES.values()) + r")$", re.MULTILINE)

_FLOAT32_MAX = float(np.finfo(np.float32).max)
_FLOAT32_TINY = float(np.finfo(np.float32).tiny)  # Smallest normal; drivers may flush below.
_INT32_MIN, _INT32_MAX = -(2**31), 2**31 - 1


def shader_root() -> Path:
    """The folder that holds the shader library (see `beamviz.resources`)."""
    return data_folder("shaders")


def format_define(name: str, value: DefineValue) -> str:
    """Write one Python value as the body of ``#define name <body>``.

    Parameters
    ----------
    name
        Macro name; used only in error messages.
    value
        bool -> ``1``/``0``; int -> decimal (must fit int32); float -> ``repr`` (always has a
        ``.`` or an exponent, so GLSL types it float; must be finite and representable as a
        normal float32, or zero); str -> verbatim (one line); None -> empty (a flag).
        numpy scalars count as their Python kinds.

    Returns
    -------
    str
        The macro body.

    Raises
    ------
    TypeError, ValueError
        For other types, or values that GLSL would read differently from Python.
    """
    if value is None:
        return ""
    if isinstance(value, bool | np.bool_):
        return "1" if value else "0"
    if isinstance(value, numbers.Integral):
        number = int(value)
        if not _INT32_MIN <= number <= _INT32_MAX:
            raise ValueError(f"define {name}={number} does not fit a GLSL int (32 bits)")
        return str(number)
    if isinstance(value, numbers.Real):
        real = float(value)
        if not math.isfinite(real) or abs(real) > _FLOAT32_MAX:
            raise ValueError(f"define {name}={real!r} is not a finite float32")
        if real != 0.0 and abs(real) < _FLOAT32_TINY:
            raise ValueError(
                f"define {name}={real!r} is below the smallest normal float32 "
                f"({_FLOAT32_TINY:g}); GLSL may read it as 0"
            )
        text = repr(real)  # Shortest round-trip form: "3.0", "1e-05", "1.5e+20".
        if not any(c in text for c in ".eE"):
            text += ".0"
        return text
    if isinstance(value, str):
        if "\n" in value or "\r" in value:
            raise ValueError(f"define {name} has a newline in its value {value!r}")
        return value
    raise TypeError(
        f"define {name} has unsupported type {type(value).__name__}; "
        "use bool, int, float, str or None"
    )


@dataclass(frozen=True)
class SourceMap:
    """Maps the encoded ``#line`` numbers of one generated stage back to files.

    Attributes
    ----------
    files
        File name of each source-string number K; K = 0 is the generated preamble.
    included_from
        For each K, ``(parent K, line in the parent)`` of the ``#include`` that pulled it in,
        or None for the preamble and the program's own file.
    preamble
        The preamble's lines (``#version``, the stage and user defines).
    """

    files: tuple[str, ...]
    included_from: tuple[tuple[int, int] | None, ...]
    preamble: tuple[str, ...]

    def locate(self, encoded_line: int) -> tuple[int, int]:
        """Return ``(K, line in file K)`` for an encoded line number (K may be out of range)."""
        return divmod(encoded_line, LINE_STRIDE)

    def include_chain(self, k: int) -> tuple[str, ...]:
        """``"file:line"`` of each ``#include`` leading to file K, innermost first."""
        chain: list[str] = []
        parent = self.included_from[k] if 0 <= k < len(self.included_from) else None
        while parent is not None:
            parent_k, line = parent
            chain.append(f"{self.files[parent_k]}:{line}")
            parent = self.included_from[parent_k]
        return tuple(chain)


@dataclass(frozen=True)
class ShaderSource:
    """One generated stage: the text given to the driver and the map back to the files."""

    name: str
    stage: str
    text: str
    source_map: SourceMap


@dataclass(frozen=True)
class ShaderDiagnostic:
    """One driver message mapped back to a file.

    Attributes
    ----------
    file
        The file the message points into (``"<preamble>"`` for generated lines).
    line
        1-based line in ``file`` (0 when the driver gave none).
    message
        The driver's text after the location.
    include_chain
        ``"file:line"`` of each ``#include`` that led to ``file``, innermost first.
    """

    file: str
    line: int
    message: str
    include_chain: tuple[str, ...] = ()

    def __str__(self) -> str:
        where = f"{self.file}:{self.line}" if self.line else self.file
        text = f"{where}: {self.message}"
        if self.include_chain:
            text += " [included from " + ", from ".join(self.include_chain) + "]"
        return text


class ShaderError(RuntimeError):
    """A shader could not be loaded, preprocessed, compiled or linked.

    Attributes
    ----------
    name
        The program's file name (relative to the shader root).
    stage
        The stage macro that failed (``"FRAGMENT_SHADER"``), or None (link, preprocessing).
    diagnostics
        Driver messages mapped to files; empty for preprocessing errors.
    log
        The raw driver log, if any.
    """

    def __init__(
        self,
        message: str,
        *,
        name: str,
        stage: str | None = None,
        diagnostics: Iterable[ShaderDiagnostic] = (),
        log: str = "",
    ) -> None:
        super().__init__(message)
        self.name = name
        self.stage = stage
        self.diagnostics = tuple(diagnostics)
        self.log = log


@dataclass
class _Expansion:
    """Working state while one stage's text is assembled."""

    lines: list[str] = field(default_factory=list)
    files: list[str] = field(default_factory=lambda: [_PREAMBLE])
    included_from: list[tuple[int, int] | None] = field(default_factory=lambda: [None])
    guards: dict[str, str] = field(default_factory=dict)


class ShaderLibrary:
    """Loads ``.glsl`` files from one root folder and builds cached moderngl programs.

    Parameters
    ----------
    root
        Folder that holds the shaders; defaults to ``shader_root()``.
    max_include_depth
        Longest allowed chain of nested ``#include``\\ s (the program's file is depth 0).
    glsl_version
        Written as ``#version <glsl_version>`` at the top of every stage.

    Notes
    -----
    Programs are cached per context (weakly, so a released context frees its entries) and by
    ``(file name, defines, varyings)``. Defines are part of the key after formatting, so
    ``{"N": 1}`` and ``{"N": True}`` share a program (same GLSL) while ``{"N": 1.0}`` does not.
    Files are re-read on every cache miss; call ``clear()`` after editing shaders on disk.
    """

    def __init__(
        self,
        root: Path | str | None = None,
        *,
        max_include_depth: int = 16,
        glsl_version: str = GLSL_VERSION,
    ) -> None:
        self.root = Path(root) if root is not None else shader_root()
        if not self.root.is_dir():
            raise FileNotFoundError(f"shader root {self.root} is not a folder")
        self.max_include_depth = max_include_depth
        self.glsl_version = glsl_version
        self._programs: weakref.WeakKeyDictionary[
            moderngl.Context, dict[tuple[object, ...], moderngl.Program | moderngl.ComputeShader]
        ] = weakref.WeakKeyDictionary()

    # ----------------------------------------------------------------------------------------
    # Files and preprocessing

    def _normalise(self, name: str, *, where: str) -> str:
        """Check a shader name and return it in canonical ``a/b.glsl`` form."""
        if not name or "\\" in name:
            raise ShaderError(f"{where}: bad shader name {name!r} (use a/b.glsl)", name=name)
        path = PurePosixPath(name)
        parts: list[str] = []
        for part in path.parts:
            if part == "..":
                if not parts:
                    raise ShaderError(
                        f"{where}: {name!r} leaves the shader root {self.root}", name=name
                    )
                parts.pop()
            elif part not in (".", "/"):
                parts.append(part)
        if path.is_absolute() or not parts:
            raise ShaderError(f"{where}: {name!r} must be relative to {self.root}", name=name)
        return "/".join(parts)

    def _read(self, name: str, *, where: str) -> list[str]:
        path = self.root / name
        try:
            text = path.read_text(encoding="utf-8")
        except FileNotFoundError:
            raise ShaderError(
                f"{where}: no shader file {name!r} under {self.root}", name=name
            ) from None
        except (OSError, UnicodeDecodeError) as exc:
            raise ShaderError(f"{where}: cannot read {path}: {exc}", name=name) from exc
        lines = text.splitlines()
        if len(lines) >= LINE_STRIDE:
            raise ShaderError(
                f"{name} has {len(lines)} lines; the #line numbering allows {LINE_STRIDE - 1}",
                name=name,
            )
        return lines

    def stages(self, name: str) -> tuple[str, ...]:
        """Return the stage macros that the program file ``name`` guards, in pipeline order.

        Only the program's own file is scanned (comments removed), so a helper that an include
        guards with ``#ifdef FRAGMENT_SHADER`` does not add a stage.
        """
        name = self._normalise(name, where="program")
        text = _COMMENT_RE.sub("", "\n".join(self._read(name, where="program")))
        found = set(_STAGE_RE.findall(text))
        return tuple(stage for stage in STAGES if stage in found)

    def _emit_file(self, exp: _Expansion, name: str, stack: tuple[str, ...]) -> None:
        """Append file ``name`` (with its includes expanded) to ``exp``."""
        k = len(exp.files) - 1  # Registered by the caller.
        base = k * LINE_STRIDE
        lines = self._read(name, where="program")
        exp.lines.append(f"#line {base + 1} {k}")
        for number, line in enumerate(lines, start=1):
            where = f"{name}:{number}"
            match = _INCLUDE_RE.match(line)
            if match is not None:
                if match.group("quoted") is None:
                    raise ShaderError(
                        f'{where}: write #include "path/relative/to/root.glsl", '
                        f"got {line.strip()!r}",
                        name=stack[0],
                    )
                target = self._normalise(match.group("quoted"), where=where)
                if target in stack:
                    cycle = " -> ".join((*stack[stack.index(target) :], target))
                    raise ShaderError(f"{where}: #include cycle: {cycle}", name=stack[0])
                if not (self.root / target).is_file():
                    raise ShaderError(
                        f"{where}: #include {target!r}: no such file under {self.root}",
                        name=stack[0],
                    )
                if len(stack) > self.max_include_depth:
                    raise ShaderError(
                        f"{where}: #include nesting deeper than {self.max_include_depth}: "
                        + " -> ".join((*stack, target)),
                        name=stack[0],
                    )
                # A generated guard (not a textual skip) makes "once per program" hold even
                # when the first include sits in a group that this stage's preprocessor skips.
                mangled = re.sub(r"[^A-Za-z0-9_]", "_", target)
                guard = exp.guards.setdefault(
                    target, f"BEAMVIZ_INCLUDED_{len(exp.guards)}_{mangled}"
                )
                exp.lines.append(f"#ifndef {guard}")
                exp.lines.append(f"#define {guard}")
                exp.files.append(target)
                exp.included_from.append((k, number))
                self._emit_file(exp, target, (*stack, target))
                exp.lines.append(f"#endif // {guard}")
                exp.lines.append(f"#line {base + number + 1} {k}")
                continue
            if _VERSION_RE.match(line):
                raise ShaderError(
                    f"{where}: remove #version; the library writes #version {self.glsl_version}",
                    name=stack[0],
                )
            exp.lines.append(line)
            if _CONDITIONAL_RE.match(line):
                exp.lines.append(f"#line {base + number + 1} {k}")

    def source(
        self, name: str, stage: str, defines: Mapping[str, DefineValue] | None = None
    ) -> ShaderSource:
        """Generate the text of one stage of program ``name``.

        Parameters
        ----------
        name
            File name relative to the root, e.g. ``"passes/beams.glsl"``.
        stage
            A key of ``STAGES``, e.g. ``"FRAGMENT_SHADER"``.
        defines
            Extra ``#define``\\ s (see ``format_define``); written after the stage macro and
            before the file, so they override ``#ifndef``-guarded defaults in ``common/``.

        Returns
        -------
        ShaderSource
            The text and its source map.
        """
        if stage not in STAGES:
            raise ValueError(f"unknown stage {stage!r}; expected one of {', '.join(STAGES)}")
        name = self._normalise(name, where="program")
        preamble = [f"#version {self.glsl_version}", f"#define {stage}"]
        for key, body in self._frozen_defines(name, defines):
            preamble.append(f"#define {key} {body}".rstrip())
        exp = _Expansion(lines=list(preamble))
        exp.files.append(name)
        exp.included_from.append(None)
        self._emit_file(exp, name, (name,))
        source_map = SourceMap(tuple(exp.files), tuple(exp.included_from), tuple(preamble))
        return ShaderSource(name, stage, "\n".join(exp.lines) + "\n", source_map)

    def _frozen_defines(
        self, name: str, defines: Mapping[str, DefineValue] | None
    ) -> tuple[tuple[str, str], ...]:
        """Validate and format the shared numeric defines (``beamviz.numerics``) and
        ``defines``, which override them; sorted, so the result is a cache key."""
        frozen: list[tuple[str, str]] = []
        for key, value in {**GLSL_DEFINES, **(defines or {})}.items():
            if not isinstance(key, str) or not _IDENT_RE.match(key):
                raise ShaderError(f"define name {key!r} is not a GLSL identifier", name=name)
            # GLSL reserves GL_ prefixes and double underscores; stage macros are ours.
            if key.startswith("GL_") or "__" in key or key in STAGES:
                raise ShaderError(f"define name {key!r} is reserved", name=name)
            try:
                frozen.append((key, format_define(key, value)))
            except (TypeError, ValueError) as exc:
                raise ShaderError(f"{name}: {exc}", name=name) from exc
        return tuple(sorted(frozen))

    # ----------------------------------------------------------------------------------------
    # Programs

    def program(
        self,
        ctx: moderngl.Context,
        name: str,
        defines: Mapping[str, DefineValue] | None = None,
        varyings: Iterable[str] | None = None,
    ) -> moderngl.Program:
        """Build (or fetch from the cache) the program in file ``name``.

        Parameters
        ----------
        ctx
            Context that owns the program.
        name
            File relative to the root. It must guard a ``VERTEX_SHADER`` stage; every other
            stage it guards (geometry, tessellation, fragment) is compiled too.
        defines
            Extra ``#define``\\ s for every stage (see ``source``).
        varyings
            Transform-feedback outputs to capture (interleaved), if any.

        Returns
        -------
        moderngl.Program
            The same object for the same (ctx, name, defines, varyings).

        Raises
        ------
        ShaderError
            On a missing file, a bad include, or a compile or link error; the message names
            the file, the included file and the line of each driver error.
        """
        name = self._normalise(name, where="program")
        varyings_key = tuple(varyings or ())
        key = ("program", name, self._frozen_defines(name, defines), varyings_key)
        cached = self._cached(ctx, key)
        if cached is not None:
            return cached  # type: ignore[return-value]

        stages = self.stages(name)
        if "COMPUTE_SHADER" in stages:
            raise ShaderError(f"{name} is a compute shader; use ShaderLibrary.compute()", name=name)
        if "VERTEX_SHADER" not in stages:
            raise ShaderError(
                f"{name} has no '#if defined VERTEX_SHADER' section (found: "
                f"{', '.join(stages) or 'no stage guards'})",
                name=name,
            )
        sources = {stage: self.source(name, stage, defines) for stage in stages}
        kwargs = {STAGES[stage]: src.text for stage, src in sources.items()}
        try:
            prog = ctx.program(**kwargs, varyings=varyings_key)
        except Exception as exc:  # moderngl.Error; imported lazily, so caught broadly.
            raise self._driver_error(name, sources, str(exc)) from None
        self._programs.setdefault(ctx, {})[key] = prog
        return prog

    def compute(
        self,
        ctx: moderngl.Context,
        name: str,
        defines: Mapping[str, DefineValue] | None = None,
    ) -> moderngl.ComputeShader:
        """Build (or fetch from the cache) the compute shader in file ``name``.

        The file guards its code with ``#if defined COMPUTE_SHADER``; otherwise as ``program``.
        """
        name = self._normalise(name, where="program")
        key = ("compute", name, self._frozen_defines(name, defines))
        cached = self._cached(ctx, key)
        if cached is not None:
            return cached  # type: ignore[return-value]
        if "COMPUTE_SHADER" not in self.stages(name):
            raise ShaderError(f"{name} has no '#if defined COMPUTE_SHADER' section", name=name)
        src = self.source(name, "COMPUTE_SHADER", defines)
        try:
            shader = ctx.compute_shader(src.text)
        except Exception as exc:
            raise self._driver_error(name, {"COMPUTE_SHADER": src}, str(exc)) from None
        self._programs.setdefault(ctx, {})[key] = shader
        return shader

    def _cached(
        self, ctx: moderngl.Context, key: tuple[object, ...]
    ) -> moderngl.Program | moderngl.ComputeShader | None:
        import moderngl

        entry = self._programs.get(ctx, {}).get(key)
        if entry is not None and isinstance(entry.mglo, moderngl.InvalidObject):
            # Someone released it; build a fresh one rather than hand out a dead object.
            del self._programs[ctx][key]
            return None
        return entry

    def clear(self) -> None:
        """Release every cached program and forget them (for example after editing files)."""
        import moderngl

        for programs in list(self._programs.values()):
            for prog in programs.values():
                if not isinstance(prog.mglo, moderngl.InvalidObject):
                    prog.release()
            programs.clear()
        self._programs.clear()

    # ----------------------------------------------------------------------------------------
    # Driver errors

    def _driver_error(
        self, name: str, sources: Mapping[str, ShaderSource], log: str
    ) -> ShaderError:
        """Turn moderngl's compile/link error text into a ShaderError with file locations."""
        stage_match = _LOG_STAGE_RE.search(log)
        stage = None
        if stage_match is not None:
            stage = next(s for s, kw in STAGES.items() if kw == stage_match.group(1))
        linking = "Linker failed" in log
        # Every stage has the same numbering (same preamble length), so any map will do when
        # the log does not say which stage failed.
        source = sources.get(stage or "", next(iter(sources.values())))
        diagnostics = [
            diag for line in log.splitlines() if (diag := _diagnose(line, source.source_map))
        ]
        what = "link" if linking else "compile"
        header = f"shader {name!r} failed to {what}"
        if stage is not None and not linking:
            header += f" ({stage.removesuffix('_SHADER').lower()} stage)"
        body = [f"  {diag}" for diag in diagnostics]
        if not body:
            body = [f"  {line}" for line in log.strip().splitlines() if line.strip()]
        return ShaderError(
            "\n".join([header + ":", *body]),
            name=name,
            stage=None if linking else stage,
            diagnostics=diagnostics,
            log=log,
        )


def _diagnose(line: str, source_map: SourceMap) -> ShaderDiagnostic | None:
    """Map one driver log line with a location to a ShaderDiagnostic (None if it has none)."""
    match = _LOCATION_RE.match(line)
    if match is None:
        return None
    encoded = int(match.group("line") or match.group("nvline"))
    k, number = source_map.locate(encoded)
    message = match.group("msg").strip()
    if k >= len(source_map.files):
        return ShaderDiagnostic(f"<source string {match.group('src')}>", encoded, message)
    if k == 0 and 0 < number <= len(source_map.preamble):
        message += f" (generated line: {source_map.preamble[number - 1]!r})"
    return ShaderDiagnostic(source_map.files[k], number, message, source_map.include_chain(k))


def set_uniform(program, name: str, value: object) -> None:
    """Set a uniform the driver kept (it drops those a variant of the program never reads)."""
    if name in program:
        program[name].value = value


def write_uniform(program, name: str, data: np.ndarray) -> None:
    """Write a float uniform array the driver kept, as float32."""
    if name in program:
        program[name].write(np.ascontiguousarray(data, np.float32).tobytes())
