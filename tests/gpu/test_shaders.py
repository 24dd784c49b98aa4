"""Tests of beamviz.gpu.shaders and of the GLSL standard library in shaders/common.

The GLSL numbers (HG phase, expm1, transmittance) are checked against float64 numpy on the
GPU through the probe programs in tests/gpu/glsl/test (see conftest.run_probe). Tests that
need only the preprocessor do not request a context and run without one.
"""

from __future__ import annotations

from pathlib import Path

import moderngl
import numpy as np
import pytest

from beamviz.gpu.shaders import (
    LINE_STRIDE,
    ShaderError,
    ShaderLibrary,
    format_define,
    shader_root,
)
from beamviz.numerics import GLSL_DEFINES, RADIUS_MIN

VS_ONLY_MAIN = "void main() { gl_Position = vec4(0.0); }"


def write(root: Path, name: str, text: str) -> None:
    path = root / name
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text, encoding="utf-8")


def lines(*rows: str) -> str:
    return "\n".join(rows) + "\n"


# ------------------------------------------------------------------------------------------
# Locating and preprocessing (no context needed)


def test_shader_root_is_the_checkout_folder() -> None:
    root = shader_root()
    assert root.name == "shaders"
    for name in ("constants", "math", "phase", "transmittance"):
        assert (root / "common" / f"{name}.glsl").is_file()


def test_include_resolution_and_numbering(tmp_path: Path) -> None:
    write(tmp_path, "lib/a.glsl", "float a_value() { return 1.0; }\n")
    write(tmp_path, "lib/b.glsl", lines('#include "lib/a.glsl"', "float b() { return a_value(); }"))
    write(
        tmp_path,
        "main.glsl",
        lines(
            "#if defined VERTEX_SHADER",
            '#include "lib/b.glsl"',
            '#include "lib/./a.glsl"',
            VS_ONLY_MAIN,
            "#endif",
        ),
    )
    lib = ShaderLibrary(tmp_path)
    src = lib.source("main.glsl", "VERTEX_SHADER")
    text = src.text
    assert text.startswith("#version 450 core\n#define VERTEX_SHADER\n")
    assert text.count("float a_value()") == 2  # Expanded twice, compiled once (guarded).
    assert src.source_map.files == (
        "<preamble>",
        "main.glsl",
        "lib/b.glsl",
        "lib/a.glsl",
        "lib/a.glsl",
    )
    assert f"#line {1 * LINE_STRIDE + 1} 1" in text
    assert f"#line {3 * LINE_STRIDE + 1} 3" in text
    # After lib/b.glsl (included on line 2 of main) numbering resumes at main line 3.
    assert f"#line {1 * LINE_STRIDE + 3} 1" in text
    assert src.source_map.include_chain(3) == ("lib/b.glsl:1", "main.glsl:2")
    assert lib.stages("main.glsl") == ("VERTEX_SHADER",)


def test_include_cycle_names_both_files(tmp_path: Path) -> None:
    write(tmp_path, "a.glsl", '#include "b.glsl"\n')
    write(tmp_path, "b.glsl", '// b\n#include "a.glsl"\n')
    write(tmp_path, "main.glsl", lines("#if defined VERTEX_SHADER", '#include "a.glsl"', "#endif"))
    with pytest.raises(
        ShaderError, match=r"b\.glsl:2: #include cycle: a\.glsl -> b\.glsl -> a\.glsl"
    ):
        ShaderLibrary(tmp_path).source("main.glsl", "VERTEX_SHADER")


def test_self_include_is_a_cycle(tmp_path: Path) -> None:
    write(
        tmp_path, "main.glsl", lines("#if defined VERTEX_SHADER", '#include "main.glsl"', "#endif")
    )
    with pytest.raises(ShaderError, match=r"cycle: main\.glsl -> main\.glsl"):
        ShaderLibrary(tmp_path).source("main.glsl", "VERTEX_SHADER")


def test_include_depth_limit(tmp_path: Path) -> None:
    for i in range(5):
        write(tmp_path, f"d{i}.glsl", f'#include "d{i + 1}.glsl"\n')
    write(tmp_path, "d5.glsl", "// bottom\n")
    with pytest.raises(ShaderError, match="nesting deeper than 3"):
        ShaderLibrary(tmp_path, max_include_depth=3).source("d0.glsl", "VERTEX_SHADER")
    ShaderLibrary(tmp_path, max_include_depth=5).source("d0.glsl", "VERTEX_SHADER")


@pytest.mark.parametrize(
    ("include", "match"),
    [
        (
            '#include "lib/missing.glsl"',
            r"main\.glsl:2: #include 'lib/missing\.glsl': no such file",
        ),
        (
            '#include "../outside.glsl"',
            r"main\.glsl:2: '\.\./outside\.glsl' leaves the shader root",
        ),
        ("#include <common/math.glsl>", r'main\.glsl:2: write #include "path'),
        ("#version 330", r"main\.glsl:2: remove #version"),
    ],
)
def test_bad_directives_name_file_and_line(tmp_path: Path, include: str, match: str) -> None:
    write(tmp_path, "main.glsl", lines("#if defined VERTEX_SHADER", include, "#endif"))
    with pytest.raises(ShaderError, match=match):
        ShaderLibrary(tmp_path).source("main.glsl", "VERTEX_SHADER")


def test_stage_detection_ignores_comments_and_includes(tmp_path: Path) -> None:
    write(tmp_path, "helper.glsl", "#ifdef GEOMETRY_SHADER\n#endif\n")
    write(
        tmp_path,
        "main.glsl",
        lines(
            "// a GEOMETRY_SHADER mentioned in a comment is not a stage",
            '#include "helper.glsl"',
            "#if defined FRAGMENT_SHADER",
            "#endif",
            "#if defined VERTEX_SHADER",
            "#endif",
        ),
    )
    assert ShaderLibrary(tmp_path).stages("main.glsl") == ("VERTEX_SHADER", "FRAGMENT_SHADER")


@pytest.mark.parametrize(
    ("value", "text"),
    [
        (3.0, "3.0"),
        (1e-5, "1e-05"),
        (-2.5e20, "-2.5e+20"),
        (0.0, "0.0"),
        (np.float32(0.5), "0.5"),
        (7, "7"),
        (np.int64(-3), "-3"),
        (True, "1"),
        (False, "0"),
        (np.bool_(True), "1"),
        (None, ""),
        ("vec3(1.0, 0.0, 0.0)", "vec3(1.0, 0.0, 0.0)"),
    ],
)
def test_format_define(value: object, text: str) -> None:
    assert format_define("X", value) == text  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("value", "error"),
    [
        (float("nan"), ValueError),
        (float("inf"), ValueError),
        (1e39, ValueError),  # Overflows float32.
        (1e-40, ValueError),  # Below the smallest normal float32.
        (2**31, ValueError),  # Overflows int32.
        ("a\nb", ValueError),
        (object(), TypeError),
        ([1.0], TypeError),
    ],
)
def test_format_define_rejects(value: object, error: type[Exception]) -> None:
    with pytest.raises(error):
        format_define("X", value)  # type: ignore[arg-type]


@pytest.mark.parametrize("name", ["GL_FOO", "A__B", "VERTEX_SHADER", "1ABC", "A-B"])
def test_reserved_or_bad_define_names(tmp_path: Path, name: str) -> None:
    write(tmp_path, "main.glsl", lines("#if defined VERTEX_SHADER", "#endif"))
    with pytest.raises(ShaderError, match="define name"):
        ShaderLibrary(tmp_path).source("main.glsl", "VERTEX_SHADER", {name: 1})


def test_defines_follow_the_stage_macro_sorted(tmp_path: Path) -> None:
    """The caller's defines and the shared ones (beamviz.numerics), sorted by name."""
    write(tmp_path, "main.glsl", lines("#if defined VERTEX_SHADER", "#endif"))
    src = ShaderLibrary(tmp_path).source("main.glsl", "VERTEX_SHADER", {"B": 2.0, "A": None})
    shared = {f"#define {k} {v!r}": k for k, v in GLSL_DEFINES.items()}
    expected = sorted([*shared, "#define A", "#define B 2.0"],
                      key=lambda line: shared.get(line, line.split()[1]))
    assert src.source_map.preamble == ("#version 450 core", "#define VERTEX_SHADER", *expected)


def test_shared_constants_are_required(gpu_ctx: moderngl.Context, tmp_path: Path) -> None:
    """A program compiled without the shared defines fails loudly instead of using copies."""
    source = "#version 450 core\n#define FRAGMENT_SHADER\n" + (
        shader_root() / "common" / "constants.glsl").read_text() + "\nvoid main() {}\n"
    with pytest.raises(moderngl.Error, match="shared constants missing"):
        gpu_ctx.program(vertex_shader="#version 450 core\nvoid main() {}\n",
                        fragment_shader=source)


# ------------------------------------------------------------------------------------------
# Compiling, linking, caching


def test_diamond_and_cross_stage_includes_compile(
    gpu_ctx: moderngl.Context, tmp_path: Path
) -> None:
    # phase.glsl and math.glsl both include constants.glsl; the vertex stage's include of
    # math.glsl sits in a group the fragment stage skips. Redefinitions or a missing function
    # would fail to compile.
    write(
        tmp_path,
        "main.glsl",
        lines(
            "#if defined VERTEX_SHADER",
            '#include "common/math.glsl"',
            "void main() { gl_Position = vec4(sqr(0.5)); }",
            "#endif",
            "#if defined FRAGMENT_SHADER",
            '#include "common/phase.glsl"',
            '#include "common/math.glsl"',
            '#include "common/transmittance.glsl"',
            "out vec4 out_color;",
            "void main() { out_color = vec4(hg_phase(1.0, 0.0, 0.5) * INV_4PI * sqr(2.0)); }",
            "#endif",
        ),
    )
    common = shader_root() / "common"
    for path in common.glob("*.glsl"):
        write(tmp_path, f"common/{path.name}", path.read_text(encoding="utf-8"))
    lib = ShaderLibrary(tmp_path)
    lib.program(gpu_ctx, "main.glsl")
    lib.program(gpu_ctx, "main.glsl", {"BEAMVIZ_DEBUG": None})


def test_compile_error_names_included_file_and_line(
    gpu_ctx: moderngl.Context, tmp_path: Path
) -> None:
    write(tmp_path, "lib/ok.glsl", lines("// fine", "float ok() { return 1.0; }"))
    write(
        tmp_path,
        "lib/bad.glsl",
        lines("// line 1", "// line 2", "float bad() { return undefined_x; }"),
    )
    write(
        tmp_path,
        "main.glsl",
        lines(
            "#if defined VERTEX_SHADER",
            VS_ONLY_MAIN,
            "#endif",
            "#if defined FRAGMENT_SHADER",
            '#include "lib/ok.glsl"',
            '#include "lib/bad.glsl"',
            "out vec4 out_color;",
            "void main() { out_color = vec4(bad()); }",
            "#endif",
        ),
    )
    with pytest.raises(ShaderError) as info:
        ShaderLibrary(tmp_path).program(gpu_ctx, "main.glsl", {"SOME_DEFINE": 1.5})
    error = info.value
    assert error.stage == "FRAGMENT_SHADER"
    located = {(d.file, d.line) for d in error.diagnostics}
    assert located == {("lib/bad.glsl", 3)}
    assert error.diagnostics[0].include_chain == ("main.glsl:6",)
    message = str(error)
    assert "'main.glsl' failed to compile (fragment stage)" in message
    assert "lib/bad.glsl:3: " in message
    assert "undefined_x" in message
    assert "[included from main.glsl:6]" in message


def test_error_after_include_in_a_skipped_group_maps_to_the_right_line(
    gpu_ctx: moderngl.Context, tmp_path: Path
) -> None:
    # The vertex-only include is skipped by the fragment stage's preprocessor, which then
    # ignores its #line directives too; the numbering must recover at #endif.
    write(tmp_path, "long.glsl", "".join(f"// filler {i}\n" for i in range(40)))
    write(
        tmp_path,
        "main.glsl",
        lines(
            "#if defined VERTEX_SHADER",
            '#include "long.glsl"',
            VS_ONLY_MAIN,
            "#endif",
            "#if defined FRAGMENT_SHADER",
            "out vec4 out_color;",
            "void main() { out_color = vec4(not_declared); }",
            "#endif",
        ),
    )
    with pytest.raises(ShaderError) as info:
        ShaderLibrary(tmp_path).program(gpu_ctx, "main.glsl")
    assert {(d.file, d.line) for d in info.value.diagnostics} == {("main.glsl", 7)}
    assert "main.glsl:7: " in str(info.value)


def test_link_error_is_a_shader_error(gpu_ctx: moderngl.Context, tmp_path: Path) -> None:
    write(
        tmp_path,
        "main.glsl",
        lines(
            "#if defined VERTEX_SHADER",
            VS_ONLY_MAIN,
            "#endif",
            "#if defined FRAGMENT_SHADER",
            "in float v_missing;",
            "out vec4 out_color;",
            "void main() { out_color = vec4(v_missing); }",
            "#endif",
        ),
    )
    with pytest.raises(ShaderError, match=r"'main\.glsl' failed to link") as info:
        ShaderLibrary(tmp_path).program(gpu_ctx, "main.glsl")
    assert "v_missing" in str(info.value)


def test_program_needs_a_vertex_stage(gpu_ctx: moderngl.Context, tmp_path: Path) -> None:
    write(tmp_path, "main.glsl", lines("#if defined FRAGMENT_SHADER", "#endif"))
    with pytest.raises(ShaderError, match="no '#if defined VERTEX_SHADER' section"):
        ShaderLibrary(tmp_path).program(gpu_ctx, "main.glsl")


def test_program_cache(gpu_ctx: moderngl.Context, glsl_root: Path) -> None:
    lib = ShaderLibrary(glsl_root)
    name = "test/hg_scalar_probe.glsl"
    first = lib.program(gpu_ctx, name, {"A": 1, "B": 2.0})
    assert lib.program(gpu_ctx, name, {"B": 2.0, "A": 1}) is first
    assert lib.program(gpu_ctx, "test/./hg_scalar_probe.glsl", {"A": True, "B": 2.0}) is first
    other = lib.program(gpu_ctx, name, {"A": 1, "B": 3.0})
    assert other is not first
    first.release()
    rebuilt = lib.program(gpu_ctx, name, {"A": 1, "B": 2.0})
    assert rebuilt is not first
    assert lib.program(gpu_ctx, name, {"A": 1, "B": 2.0}) is rebuilt
    lib.clear()
    assert lib.program(gpu_ctx, name, {"A": 1, "B": 2.0}) is not rebuilt
    lib.clear()


@pytest.mark.parametrize("f_value", [3.0, 1e-05, -2.5e20, 0.1])
def test_define_injection_types_and_values(run_probe, f_value: float) -> None:
    defines = {"F_VALUE": f_value, "I_VALUE": 7, "B_VALUE": True, "PARALLEL_EPS": 2.5e-6}
    out = run_probe("test/define_probe.glsl", defines=defines, size=(2, 1))
    values, kinds = out[0, 0], out[0, 1]
    expected = np.array([f_value, 7.0, 1.0, 2.5e-6], np.float32)
    np.testing.assert_array_equal(values, expected)
    # F_VALUE and the PARALLEL_EPS override parse as float, I_VALUE as int; RADIUS_MIN is the
    # shared value every program gets from beamviz.numerics.
    np.testing.assert_array_equal(kinds, np.array([1.0, 2.0, 1.0, RADIUS_MIN], np.float32))


# ------------------------------------------------------------------------------------------
# GLSL standard library numbers

G_VALUES = [-0.999, -0.5, 0.0, 1e-6, 0.3, 0.9, 0.99, 0.999]
# Targets as (1 - cos) for the forward half and (1 + cos) for the backward half, so that the
# directions can be built with angles whose cosine is not representable in float32.
ONE_MINUS_COS = [0.0, 1e-7, 3e-7, 1e-6, 1e-5, 1e-4, 1e-3, 1e-2, 0.1, 0.5, 1.0]
ONE_PLUS_COS = [0.0, 1e-7, 1e-6, 1e-5, 1e-4, 1e-3, 1e-2, 0.1, 0.5]


def hg_reference(cos: np.ndarray, g: float) -> np.ndarray:
    """Henyey-Greenstein in float64, written the textbook way (cancellation-free in float64)."""
    return (1.0 - g * g) / (4.0 * np.pi * (1.0 + g * g - 2.0 * g * cos) ** 1.5)


def direction_pairs(seed: int = 7, per_angle: int = 6) -> tuple[np.ndarray, np.ndarray]:
    """Float32 unit-vector pairs (N, 4) at the angles of ONE_MINUS_COS / ONE_PLUS_COS."""
    rng = np.random.default_rng(seed)
    angles = [2.0 * np.arcsin(np.sqrt(d / 2.0)) for d in ONE_MINUS_COS]
    angles += [np.pi - 2.0 * np.arcsin(np.sqrt(d / 2.0)) for d in ONE_PLUS_COS]
    w_in, w_out = [], []
    for theta in angles:
        for i in range(per_angle):
            a = rng.normal(size=3) if i else np.array([0.0, 0.0, 1.0])
            a /= np.linalg.norm(a)
            p = np.cross(a, rng.normal(size=3))
            p /= np.linalg.norm(p)
            w_in.append(a)
            w_out.append(np.cos(theta) * a + np.sin(theta) * p)
    pad = np.zeros((len(w_in), 1))
    return (
        np.hstack([np.array(w_in), pad]).astype(np.float32),
        np.hstack([np.array(w_out), pad]).astype(np.float32),
    )


def exact_cos(w_in: np.ndarray, w_out: np.ndarray) -> np.ndarray:
    """Cosine of the angle between the float32 vectors actually uploaded, in float64."""
    a, b = w_in[:, :3].astype(np.float64), w_out[:, :3].astype(np.float64)
    return np.sum(a * b, axis=1) / (np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1))


def assert_hg_close(got: np.ndarray, ref: np.ndarray, what: str) -> None:
    # Relative error < 1e-3, loosened to 2e-3 where the value itself exceeds 1e5 (the
    # g = 0.999 forward peak, where 1 - g carries float32 rounding of g).
    rel = np.abs(got.astype(np.float64) - ref) / ref
    tol = np.where(ref > 1e5, 2e-3, 1e-3)
    bad = ~(rel < tol)
    assert not bad.any(), f"{what}: worst relative error {rel.max():.3g} at ref {ref[bad][:5]}"


@pytest.mark.parametrize("g", G_VALUES)
def test_hg_phase_matches_float64(run_probe, g: float) -> None:
    w_in, w_out = direction_pairs()
    g32 = float(np.float32(g))
    out = run_probe(
        "test/hg_dirs_probe.glsl", {"u_w_in": w_in, "u_w_out": w_out}, uniforms={"u_g": g32}
    )[0]
    cos = exact_cos(w_in, w_out)
    ref = hg_reference(cos, g32)
    assert np.isfinite(out).all()

    # hg_phase_dirs: accurate at both peaks.
    assert_hg_close(out[:, 1], ref, f"hg_phase_dirs g={g}")
    # hg_phase(cos, one_minus_cos, g): for g < 0 it relies on 1 + cos from the float32 dot
    # product, so its backward peak is only as good as that (documented in phase.glsl).
    scalar_ok = (g32 >= 0.0) | (1.0 + cos > 1e-3)
    assert_hg_close(out[scalar_ok, 0], ref[scalar_ok], f"hg_phase g={g}")
    # The cross-product forms of 1 -+ cos themselves.
    one_minus, one_plus = 1.0 - cos, 1.0 + cos
    small = one_minus < 0.5
    np.testing.assert_allclose(out[small, 2], one_minus[small], rtol=1e-4, atol=1e-12)
    small = one_plus < 0.5
    np.testing.assert_allclose(out[small, 3], one_plus[small], rtol=1e-4, atol=1e-12)


def test_hg_phase_is_isotropic_below_threshold(run_probe) -> None:
    w_in, w_out = direction_pairs(per_angle=1)
    out = run_probe("test/hg_dirs_probe.glsl", {"u_w_in": w_in, "u_w_out": w_out}, {"u_g": 1e-6})
    np.testing.assert_array_equal(out[0, :, :2], np.float32(1.0 / (4.0 * np.pi)))


def test_hg_forward_peak_value(run_probe) -> None:
    # Peak (1 + g) / (4 pi (1 - g)^2): 1.58e3 at g = 0.99 (docs/theory.md 6).
    w = np.array([[0.0, 0.0, 1.0, 0.0]], np.float32)
    g = float(np.float32(0.99))
    out = run_probe("test/hg_dirs_probe.glsl", {"u_w_in": w, "u_w_out": w}, {"u_g": g})
    peak = (1.0 + g) / (4.0 * np.pi * (1.0 - g) ** 2)
    np.testing.assert_allclose(out[0, 0, :2], peak, rtol=1e-5)
    assert 1.57e3 < peak < 1.59e3


@pytest.mark.parametrize("g", [-0.5, 0.0, 0.3, 0.9])
def test_hg_phase_integrates_to_one(run_probe, g: float) -> None:
    # Integral over the sphere = 2 pi * integral of f(mu) over mu in [-1, 1]. Substitute
    # 1 - mu = 2 t^2 (t in [0, 1]), which packs samples into the forward peak; d mu = 4 t dt.
    t = np.linspace(0.0, 1.0, 4097)
    one_minus = 2.0 * t * t
    samples = np.zeros((t.size, 4))
    samples[:, 0] = 1.0 - one_minus
    samples[:, 1] = one_minus
    out = run_probe("test/hg_scalar_probe.glsl", {"u_cos": samples}, {"u_g": g})
    f = out[0, :, 0].astype(np.float64)
    integrand = 2.0 * np.pi * f * 4.0 * t
    h = t[1] - t[0]
    simpson = (
        h
        / 3.0
        * (
            integrand[0]
            + 4.0 * integrand[1:-1:2].sum()
            + 2.0 * integrand[2:-1:2].sum()
            + integrand[-1]
        )
    )
    assert abs(simpson - 1.0) < 1e-4


def test_expm1_neg_over_and_transmittance(run_probe) -> None:
    y = np.concatenate([np.geomspace(1e-9, 50.0, 60), [0.0999, 0.1, 0.1001]])
    cases = [(v / length, length) for v in y for length in (1.0, 3.7)]
    cases += [(0.0, 2.5), (-1e-3, 1.0), (-0.05, 2.0), (1e-6, 1e4)]
    x = np.array([c[0] for c in cases])
    length = np.array([c[1] for c in cases])
    tau = np.resize([0.0, 1e-8, 0.5, 1.0, 10.0, 50.0, 86.9, 87.1, 100.0, 1e30, np.inf], x.size)
    dist = np.resize([0.0, 0.5, 2.0, np.inf], x.size)
    args = np.stack([x, length, tau, dist], axis=1)
    out = run_probe("test/exp_probe.glsl", {"u_args": args})[0].astype(np.float64)

    args32 = args.astype(np.float32).astype(np.float64)  # What the GPU received.
    x32, l32, tau32, dist32 = args32.T
    nonzero = x32 != 0.0
    ref = l32.copy()
    ref[nonzero] = -np.expm1(-x32[nonzero] * l32[nonzero]) / x32[nonzero]
    # Without the series the cancellation costs ~6e-8 / (x L): 6e-4 at x L = 1e-4.
    np.testing.assert_allclose(out[:, 0], ref, rtol=1e-5)
    np.testing.assert_array_equal(out[:, 1], out[:, 0])

    finite = tau32 <= 87.0
    np.testing.assert_allclose(out[finite, 2], np.exp(-tau32[finite]), rtol=1e-5)
    assert (out[~finite, 2] == 0.0).all()

    # transmittance(vec3(x), dist), with sigma_t = x >= 0; vacuum gives 1 even at dist = inf.
    physical = x32 >= 0.0
    with np.errstate(invalid="ignore"):  # 0 * inf, replaced just below.
        tau_tr = x32 * dist32
    tau_tr[x32 == 0.0] = 0.0
    ref_tr = np.where(tau_tr > 87.0, 0.0, np.exp(-np.minimum(tau_tr, 87.0)))
    np.testing.assert_allclose(out[physical, 3], ref_tr[physical], rtol=1e-5, atol=0.0)
    assert np.isfinite(out[physical]).all()


def test_compute_shader_through_the_library(
    gpu_ctx: moderngl.Context, glsl_lib: ShaderLibrary
) -> None:
    shader = glsl_lib.compute(gpu_ctx, "test/compute_probe.glsl", {"SCALE": 0.5})
    assert glsl_lib.compute(gpu_ctx, "test/compute_probe.glsl", {"SCALE": 0.5}) is shader
    buffer = gpu_ctx.buffer(reserve=8 * 4)
    try:
        buffer.bind_to_storage_buffer(0)
        shader.run(group_x=2)
        gpu_ctx.memory_barrier()
        values = np.frombuffer(buffer.read(), np.float32)
    finally:
        buffer.release()
    np.testing.assert_array_equal(values, np.arange(8, dtype=np.float32) * 0.5)
    with pytest.raises(ShaderError, match=r"use ShaderLibrary\.compute"):
        glsl_lib.program(gpu_ctx, "test/compute_probe.glsl", {"SCALE": 0.5})
