"""One set of flag names across the commands, `render --from`, and quiet progress bars.

`render --from IMAGE` must remake the image it names exactly (same pixels, same header) from
the scene file and what the image records, and refuse with one line when the scene file has
changed since.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from beamviz import cli
from beamviz.output.exr import read_exr
from tests.unit.test_cli_errors import SPOTLIGHT_FOG, assert_clean_error, run_cli

RENDERING = ("render", "view", "compare", "converge", "reference", "bench")
# A tiny CPU render whose settings all differ from the scene file's, so --from must take
# every one of them from the image rather than from the file.
TINY_CPU = ["--width", "9", "--height", "7", "--passes", "3", "--beams-per-pass", "60",
            "--seed", "5", "--alpha", "0.6", "--radius", "0.05", "--kernel", "epanechnikov",
            "--backend", "cpu", "--quiet"]


def subcommand_help(command: str) -> str:
    parser = cli.build_parser()
    action = next(a for a in parser._subparsers._group_actions if a.dest == "command")
    return action.choices[command].format_help()


@pytest.mark.parametrize("command", RENDERING)
def test_every_rendering_command_takes_the_same_film_and_seed_flags(command: str) -> None:
    text = subcommand_help(command)
    for flag in ("--width", "--height", "--seed"):
        assert flag in text, (command, flag)
    if command != "view":
        assert "--quiet" in text, command
    for old in ("--size", "--paths", "--max-passes", "--save-dir", "--out "):
        assert old not in text, (command, old)  # old spellings work but are hidden


def test_flag_names_and_defaults_agree() -> None:
    parse = cli.build_parser().parse_args
    scene = "spotlight_fog"
    assert parse(["compare", scene]).backend == "gpu"
    assert parse(["converge", scene, "--time-budget", "1"]).backend == "gpu"
    assert parse(["compare", scene, "--out-dir", "x"]).out_dir == Path("x")
    assert parse(["converge", scene, "--time-budget", "1", "--out", "y"]).out_dir == Path("y")
    assert parse(["view", scene, "--max-passes", "4"]).passes == 4
    assert parse(["view", scene, "--save-dir", "z"]).out_dir == Path("z")
    assert parse(["bench", "--paths", "10,20"]).beams_per_pass == "10,20"
    assert parse(["bench", "--size", "32"]).size == 32
    for command in ("render", "compare", "converge"):
        args = [command, scene] + (["-o", "a.exr"] if command == "render" else []) + (
            ["--time-budget", "1"] if command == "converge" else [])
        parsed = parse([*args, "--beams-per-pass", "7", "--passes", "2"])
        assert (parsed.beams_per_pass, parsed.passes) == (7, 2), command


def test_top_level_help_lists_every_command() -> None:
    text = cli.build_parser().format_help()
    for command in (*RENDERING, "info", "scenes"):
        assert command in text, command


def test_render_from_an_exr_remakes_it_exactly(tmp_path: Path) -> None:
    scene = tmp_path / "fog.toml"
    scene.write_text(SPOTLIGHT_FOG.read_text(encoding="utf-8"), encoding="utf-8")
    first = run_cli("render", scene, "-o", tmp_path / "a.exr", *TINY_CPU, cwd=tmp_path)
    assert first.returncode == 0, first.stderr
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()  # the record names the scene by its absolute path
    again = run_cli("render", "--from", tmp_path / "a.exr", "-o", "b.exr", "--quiet",
                    cwd=elsewhere)
    assert again.returncode == 0, again.stderr
    a_pixels, a_meta = read_exr(tmp_path / "a.exr")
    b_pixels, b_meta = read_exr(elsewhere / "b.exr")
    assert a_pixels.shape == (7, 9, 3) and a_pixels.max() > 0
    np.testing.assert_array_equal(a_pixels, b_pixels)
    assert a_meta == b_meta

    scene.write_text(scene.read_text(encoding="utf-8").replace("alpha = 0.8", "alpha = 0.7"),
                     encoding="utf-8")
    changed = run_cli("render", "--from", tmp_path / "a.exr", "-o", "c.exr", cwd=elsewhere)
    assert_clean_error(changed, "--from", "has changed", "SHA-256")
    assert not (elsewhere / "c.exr").exists()


def test_render_from_a_viewer_save(tmp_path: Path) -> None:
    """A viewer's JSON sidecar (written here as the viewer writes it) remakes the headless
    render of the same camera, film and settings."""
    from dataclasses import replace

    from beamviz.output.metadata import scene_sha256
    from beamviz.scene.load import load_scene
    from beamviz.viewer.controller import view_of

    base = load_scene(SPOTLIGHT_FOG)
    moved = replace(base, film=replace(base.film, width=8, height=6),
                    camera=replace(base.camera, position=(0.4, 1.2, 4.5), fov=35.0),
                    render=replace(base.render, beams_per_pass=80, seed=3))
    view = {**view_of(moved), "scene": str(SPOTLIGHT_FOG), "passes": 2,
            "scene_sha256": scene_sha256(str(SPOTLIGHT_FOG)), "estimator": "bb1d"}
    (tmp_path / "view.json").write_text(json.dumps(view), encoding="utf-8")
    remade = run_cli("render", "--from", "view.json", "-o", "r.exr", "--backend", "cpu",
                     "--quiet", cwd=tmp_path)
    assert remade.returncode == 0, remade.stderr
    # The same view authored as a scene file: the independent way to the same image.
    moved_file = tmp_path / "moved.toml"
    moved_file.write_text(SPOTLIGHT_FOG.read_text(encoding="utf-8")
                          .replace("position = [0.0, 1.0, 4.0]", "position = [0.4, 1.2, 4.5]")
                          .replace("fov = 40", "fov = 35"), encoding="utf-8")
    direct = run_cli("render", moved_file, "-o", "d.exr", "--backend", "cpu", "--quiet",
                     "--width", "8", "--height", "6", "--beams-per-pass", "80", "--seed", "3",
                     "--passes", "2", cwd=tmp_path)
    assert direct.returncode == 0, direct.stderr
    r_pixels, r_meta = read_exr(tmp_path / "r.exr")
    d_pixels = read_exr(tmp_path / "d.exr")[0]
    assert r_pixels.max() > 0
    np.testing.assert_array_equal(r_pixels, d_pixels)
    assert r_meta["passes"] == "2" and r_meta["seed"] == "3" and r_meta["film"] == "8x6"


@pytest.mark.parametrize(("args", "phrases"), [
    (["--from", "missing.exr"], ("--from missing.exr", "file not found")),
    (["--from", "picture.png"], ("--from picture.png", "expected a beamviz EXR")),
    (["--from", "broken.json"], ("--from broken.json", "not a viewer save")),
    ([], ("give a scene, or --from",)),
])
def test_render_from_bad_input_is_one_line(tmp_path: Path, args: list[str],
                                           phrases: tuple[str, ...]) -> None:
    (tmp_path / "picture.png").write_bytes(b"not an image")
    (tmp_path / "broken.json").write_text("{}", encoding="utf-8")
    assert_clean_error(run_cli("render", *args, "-o", "x.exr", cwd=tmp_path), *phrases)
    assert not (tmp_path / "x.exr").exists()


def test_progress_bar_writes_no_carriage_returns_off_a_terminal(tmp_path: Path) -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "beamviz.cli", "render", str(SPOTLIGHT_FOG), "-o", "p.exr",
         "--backend", "cpu", "--width", "6", "--height", "6", "--passes", "4",
         "--beams-per-pass", "30"], cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "\r" not in proc.stderr and "pass/s" not in proc.stderr
    assert "beamviz: 4 passes" in proc.stderr  # the summary still comes
