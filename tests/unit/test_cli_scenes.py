"""Bundled scenes by name (`beamviz scenes`, `beamviz render NAME` from any folder), and the
top-level `--version` and help."""

from __future__ import annotations

from pathlib import Path

import pytest

from beamviz import __version__, cli
from beamviz.output.exr import read_exr
from beamviz.resources import bundled_scenes

ROOT = Path(__file__).resolve().parents[2]
TINY = ["--width", "8", "--height", "6", "--beams-per-pass", "200", "--passes", "1",
        "--backend", "cpu", "--quiet"]


def test_scenes_lists_every_bundled_scene_on_one_line(capsys):
    assert cli.main(["scenes"]) == 0
    lines = capsys.readouterr().out.splitlines()
    expected = sorted(p.stem for p in (ROOT / "scenes").glob("*.toml"))
    assert [line.split()[0] for line in lines] == expected == list(bundled_scenes())
    assert all(len(line.split(maxsplit=1)) == 2 for line in lines)  # each has its summary


def test_a_bundled_scene_renders_by_name_from_any_folder(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert cli.main(["render", "spotlight_fog", "-o", "out.exr", *TINY]) == 0
    assert read_exr(tmp_path / "out.exr")[1]["scene"].endswith("spotlight_fog.toml")
    assert cli.main(["info", "smoke_shaft.toml"]) == 0


def test_a_path_wins_over_a_bundled_name(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "spotlight_fog").write_text("not toml at all [")
    assert cli.main(["info", "spotlight_fog"]) == 2  # the local file was read, and refused
    assert "spotlight_fog" in capsys.readouterr().err


def test_an_unknown_scene_is_one_line_naming_it(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as exit_:
        cli.main(["render", "no_such_scene", "-o", "out.exr"])
    assert exit_.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no_such_scene" in err[0] and "beamviz scenes" in err[0]
    assert not (tmp_path / "out.exr").exists()


def test_version_and_the_help_lists_every_command(capsys):
    with pytest.raises(SystemExit) as exit_:
        cli.main(["--version"])
    assert exit_.value.code == 0
    assert capsys.readouterr().out.strip() == f"beamviz {__version__}"
    with pytest.raises(SystemExit):
        cli.main(["--help"])
    help_text = capsys.readouterr().out
    for command in ("render", "view", "info", "scenes", "bench", "compare", "reference",
                    "converge"):
        assert f"    {command}" in help_text, command


@pytest.mark.parametrize("missing", ["matplotlib", "mitsuba"])
def test_converge_without_its_extra_refuses_before_any_work(tmp_path, monkeypatch, capsys,
                                                            missing):
    import sys

    monkeypatch.chdir(tmp_path)
    monkeypatch.setitem(sys.modules, missing, None)  # `import` of it now fails
    assert cli.main(["converge", "spotlight_fog", "--time-budget", "1",
                     "--out", "conv"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "beamviz[reference]" in err[0] and missing in err[0].lower()
    assert not (tmp_path / "conv").exists()
