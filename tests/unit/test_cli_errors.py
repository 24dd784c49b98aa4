"""The real `beamviz` command in a subprocess: bad input exits 2 with one clean line.

Every failure must exit with status 2, print exactly one stderr line starting with
``beamviz: error:`` (naming the scene file and key for scene errors), show no traceback and
leave nothing behind where the output would have gone (no image, no ``.partial`` temporary).
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[2]
SPOTLIGHT_FOG = REPO / "scenes" / "spotlight_fog.toml"
TINY = ["--width", "8", "--height", "8", "--passes", "1", "--beams-per-pass", "50", "--quiet"]
TIMEOUT_S = 120


def run_cli(*args: str | Path, cwd: Path) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PYTHONIOENCODING": "utf-8", "PYTHONUTF8": "1"}
    return subprocess.run(
        [sys.executable, "-m", "beamviz.cli", *map(str, args)], cwd=cwd, env=env,
        capture_output=True, text=True, encoding="utf-8", timeout=TIMEOUT_S, check=False,
    )


def assert_clean_error(proc: subprocess.CompletedProcess[str], *phrases: str) -> str:
    """Exit 2, one stderr line `beamviz: error: ...` holding every phrase, no traceback."""
    assert proc.returncode == 2, (proc.returncode, proc.stderr)
    assert "Traceback" not in proc.stderr, proc.stderr
    lines = proc.stderr.splitlines()
    assert len(lines) == 1, proc.stderr
    (line,) = lines
    assert line.startswith("beamviz: error: "), line
    for phrase in phrases:
        assert phrase in line, (phrase, line)
    return line


def scene_text(old: str = "", new: str = "") -> str:
    text = SPOTLIGHT_FOG.read_text(encoding="utf-8")
    if old:
        assert old in text, old
        text = text.replace(old, new)
    return text


@pytest.fixture
def work(tmp_path: Path) -> Path:
    """tmp_path with an empty `out` folder for the outputs."""
    (tmp_path / "out").mkdir()
    return tmp_path


def assert_nothing_written(out_dir: Path) -> None:
    leftovers = sorted(p.name for p in out_dir.iterdir())
    assert leftovers == [], leftovers


def render_broken(work: Path, text: str) -> tuple[subprocess.CompletedProcess[str], Path]:
    scene = work / "scene.toml"
    scene.write_text(text, encoding="utf-8")
    output = work / "out" / "img.exr"
    proc = run_cli("render", scene, "-o", output, "--png", work / "out" / "img.png", *TINY,
                   cwd=work)
    return proc, scene


def test_unknown_key(work: Path) -> None:
    proc, scene = render_broken(work, scene_text("g = 0.3", "g = 0.3\nasymmetry = 0.3"))
    line = assert_clean_error(proc, f"{scene}: medium[0].asymmetry: unknown key")
    assert line == (f"beamviz: error: {scene}: medium[0].asymmetry: unknown key (known keys "
                    "here: box, g, name, sigma_a, sigma_s, type)")
    assert_nothing_written(work / "out")


def test_negative_coefficient(work: Path) -> None:
    proc, scene = render_broken(work, scene_text("sigma_s = [0.25, 0.25, 0.25]",
                                                 "sigma_s = [0.25, -0.25, 0.25]"))
    assert_clean_error(proc, f"{scene}: medium[0].sigma_s[1]: must be ≥ 0, got -0.25")
    assert_nothing_written(work / "out")


def test_missing_mesh(work: Path) -> None:
    text = scene_text() + '\n[[shape]]\ntype = "mesh"\nfile = "meshes/bunny.obj"\n'
    proc, scene = render_broken(work, text)
    assert_clean_error(proc, f"{scene}: shape[2].file: mesh file not found",
                       str(work / "meshes" / "bunny.obj"))
    assert_nothing_written(work / "out")


def test_mesh_that_cannot_hold_its_medium(work: Path) -> None:
    (work / "open.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\n"
                                   "f 1 3 2\nf 1 2 4\nf 1 4 3\n", encoding="utf-8")
    text = scene_text() + (
        '\n[[medium]]\nname = "smoke"\ntype = "homogeneous"\nsigma_a = 0.1\nsigma_s = 1.0\n'
        '\n[[shape]]\ntype = "mesh"\nfile = "open.obj"\ninterior = "smoke"\n'
        'translate = [5.0, 0.0, 0.0]\n')
    proc, scene = render_broken(work, text)
    assert_clean_error(proc, f"{scene}: shape[2].interior: mesh", "is not watertight")
    assert_nothing_written(work / "out")


def test_invalid_toml(work: Path) -> None:
    proc, scene = render_broken(work, scene_text("[film]", "[film"))
    assert_clean_error(proc, f"{scene}: invalid TOML")
    assert_nothing_written(work / "out")


def test_missing_scene_file(work: Path) -> None:
    scene = work / "absent.toml"
    proc = run_cli("render", scene, "-o", work / "out" / "img.exr", *TINY, cwd=work)
    line = assert_clean_error(proc)
    assert line == f"beamviz: error: {scene}: file not found"
    assert_nothing_written(work / "out")


def test_relative_scene_path_is_reported_as_given(work: Path) -> None:
    proc = run_cli("render", "absent.toml", "-o", "out/img.exr", *TINY, cwd=work)
    line = assert_clean_error(proc)
    assert line == "beamviz: error: absent.toml: file not found"


@pytest.mark.parametrize(("flag", "value", "phrase"), [
    ("--alpha", "2", "argument --alpha: must be ≤ 1, got 2"),
    ("--alpha", "0", "argument --alpha: must be > 0, got 0"),
    ("--beams-per-pass", "0", "argument --beams-per-pass: must be ≥ 1, got 0"),
    ("--max-bounces", "-1", "argument --max-bounces: must be ≥ 0, got -1"),
    ("--passes", "0", "argument --passes: must be ≥ 1, got 0"),
    ("--radius", "-1", "argument --radius"),
    ("--kernel", "gauss", "argument --kernel: invalid choice: 'gauss'"),
    ("--beam-width", "wide", "argument --beam-width: invalid choice: 'wide'"),
    ("--passes", "many", "argument --passes"),
])
def test_bad_flag_value(work: Path, flag: str, value: str, phrase: str) -> None:
    # argparse checks every occurrence, so the bad value may follow TINY's own --passes 1.
    proc = run_cli("render", SPOTLIGHT_FOG, "-o", work / "out" / "img.exr", *TINY, flag, value,
                   cwd=work)
    assert_clean_error(proc, phrase)
    assert_nothing_written(work / "out")


def test_output_folder_does_not_exist(work: Path) -> None:
    output = work / "missing" / "img.exr"
    proc = run_cli("render", SPOTLIGHT_FOG, "-o", output, *TINY, cwd=work)
    assert_clean_error(proc, f"-o {output}", f"folder {output.parent} does not exist")
    assert not output.parent.exists()
    assert_nothing_written(work / "out")


def test_output_folder_is_a_file(work: Path) -> None:
    (work / "out" / "afile").write_text("not a folder", encoding="utf-8")
    output = work / "out" / "afile" / "img.exr"
    proc = run_cli("render", SPOTLIGHT_FOG, "-o", output, *TINY, cwd=work)
    assert_clean_error(proc, f"-o {output}")


def test_width_override_obeys_the_scene_limit(work: Path) -> None:
    proc = run_cli("render", SPOTLIGHT_FOG, "-o", work / "out" / "img.exr", *TINY,
                   "--width", "16385", "--height", "1", cwd=work)
    assert_clean_error(proc, "16384")
    assert_nothing_written(work / "out")


def test_png_folder_does_not_exist(work: Path) -> None:
    png = work / "missing" / "img.png"
    proc = run_cli("render", SPOTLIGHT_FOG, "-o", work / "out" / "img.exr", "--png", png, *TINY,
                   cwd=work)
    assert_clean_error(proc, f"--png {png}", "does not exist")
    assert not png.parent.exists()
    assert_nothing_written(work / "out")


def test_output_must_be_exr(work: Path) -> None:
    output = work / "out" / "img.png"
    proc = run_cli("render", SPOTLIGHT_FOG, "-o", output, *TINY, cwd=work)
    assert_clean_error(proc, f"-o {output}", "must end in .exr")
    assert_nothing_written(work / "out")


def test_info_reports_scene_errors_the_same_way(work: Path) -> None:
    scene = work / "scene.toml"
    scene.write_text(scene_text("cone_angle = 20", "cone_angle = 120"), encoding="utf-8")
    proc = run_cli("info", scene, cwd=work)
    assert_clean_error(proc, f"{scene}: light[0].cone_angle: must be ≤ 90, got 120")


def test_tiny_render_succeeds(work: Path) -> None:
    output = work / "out" / "img.exr"
    png = work / "out" / "img.png"
    proc = run_cli("render", SPOTLIGHT_FOG, "-o", output, "--png", png, *TINY, cwd=work)
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    assert sorted(p.name for p in (work / "out").iterdir()) == ["img.exr", "img.png"]
    assert output.stat().st_size > 0 and png.stat().st_size > 0
    assert f"wrote {output}" in proc.stderr

    from beamviz.output.exr import read_exr

    pixels, meta = read_exr(output)
    assert pixels.shape == (8, 8, 3)
    assert meta["passes"] == "1" and meta["beams_per_pass"] == "50"
    assert meta["complete"] == "yes"


@pytest.mark.parametrize(("backend", "estimator", "phrase"), [
    ("gpu", "pp3d", "--estimator pp3d: estimator 'pp3d' has no GPU implementation"),
    ("gpu", "bb4d", "--estimator bb4d: unknown estimator 'bb4d'"),
    ("cpu", "bb4d", "known: pp3d"),
])
def test_estimator_the_backend_cannot_run(work: Path, backend: str, estimator: str,
                                          phrase: str) -> None:
    proc = run_cli("render", SPOTLIGHT_FOG, "-o", work / "out" / "img.exr", *TINY,
                   "--backend", backend, "--estimator", estimator, cwd=work)
    assert_clean_error(proc, phrase)
    assert_nothing_written(work / "out")


def test_adaptive_widths_need_bb1d(work: Path) -> None:
    proc = run_cli("render", SPOTLIGHT_FOG, "-o", work / "out" / "img.exr", *TINY,
                   "--backend", "cpu", "--estimator", "bb3d", "--beam-width", "adaptive",
                   cwd=work)
    assert_clean_error(proc, "estimator 'bb3d' has fixed radii only",
                       "render.beam_width = 'adaptive' needs bb1d")
    assert_nothing_written(work / "out")


@pytest.mark.parametrize("backend", ["gpu", "cpu"])
def test_point_estimator_refuses_grid_media(work: Path, backend: str) -> None:
    proc = run_cli("render", REPO / "scenes" / "smoke_shaft.toml", "-o",
                   work / "out" / "img.exr", *TINY, "--backend", backend, "--estimator", "bp2d",
                   cwd=work)
    assert_clean_error(proc, "--estimator bp2d", "homogeneous media only")
    assert_nothing_written(work / "out")


def test_compare_on_the_gpu_refuses_cpu_only_estimators(work: Path) -> None:
    proc = run_cli("compare", SPOTLIGHT_FOG, "--estimators", "bb1d,pp3d", "--backend", "gpu",
                   "--passes", "1", "--width", "8", "--height", "8", "--out", work / "out",
                   cwd=work)
    assert_clean_error(proc, "pp3d run on the CPU only", "bb1d, bp2d")
    assert_nothing_written(work / "out")


def test_tiny_render_with_another_estimator_on_the_cpu(work: Path) -> None:
    output = work / "out" / "img.exr"
    proc = run_cli("render", SPOTLIGHT_FOG, "-o", output, *TINY, "--backend", "cpu",
                   "--estimator", "bp2d", cwd=work)
    assert proc.returncode == 0, proc.stderr

    from beamviz.output.exr import read_exr

    _, meta = read_exr(output)
    assert meta["estimator"] == "bp2d" and meta["backend"] == "cpu"


def test_render_without_jitter_is_the_unjittered_render(work: Path) -> None:
    from dataclasses import replace

    from beamviz.output.exr import read_exr
    from beamviz.render import Renderer
    from beamviz.render_cpu import CpuBackend
    from beamviz.scene.load import load_scene
    from beamviz.scene.prepare import prepare

    output = work / "out" / "img.exr"
    proc = run_cli("render", SPOTLIGHT_FOG, "-o", output, *TINY, "--backend", "cpu",
                   "--no-jitter", cwd=work)
    assert proc.returncode == 0, proc.stderr
    scene = load_scene(SPOTLIGHT_FOG)
    scene = replace(scene, film=replace(scene.film, width=8, height=8),
                    render=replace(scene.render, beams_per_pass=50))
    images = {}
    for jitter in (False, True):
        prepared = prepare(replace(scene, render=replace(scene.render, jitter=jitter)))
        renderer = Renderer(prepared, CpuBackend(prepared))
        renderer.run(1)
        images[jitter] = renderer.image.astype(np.float32)
    got = read_exr(output)[0]
    assert np.array_equal(got, images[False]) and not np.array_equal(got, images[True])
