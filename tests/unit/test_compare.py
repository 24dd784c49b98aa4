"""`beamviz.compare.run_compare` on a tiny fog box: outputs, equal-photon and equal-time
modes, the error metrics and the input checks."""

from __future__ import annotations

import csv
import math

import numpy as np
import pytest
from PIL import Image

from beamviz.compare import MIN_TILE, relative_errors, run_compare
from beamviz.errors import BeamvizInputError
from beamviz.render import Renderer
from beamviz.render_cpu import CpuBackend
from beamviz.resources import data_folder
from beamviz.scene.load import load_scene
from beamviz.scene.prepare import prepare
from tests.scenes import fog_box

NAMES = ["bb1d", "bp2d", "bb2d-beam"]


@pytest.fixture(scope="module")
def tiny():
    return prepare(fog_box(**{"film.width": 8, "film.height": 6,
                              "render.beams_per_pass": 300}))


def _read_csv(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_equal_photon_count_writes_table_csv_and_png(tiny, tmp_path):
    table = run_compare(tiny, NAMES, time_budget=None, passes=2, reference=None,
                        out_dir=tmp_path / "out")
    lines = table.splitlines()
    assert lines[0].startswith("| estimator |") and len(lines) == 2 + len(NAMES)
    rows = _read_csv(tmp_path / "out" / "compare.csv")
    assert [r["estimator"] for r in rows] == NAMES
    for r in rows:
        assert int(r["passes"]) == 2 and r["backend"] == "cpu"
        assert int(r["light_paths"]) == 600  # the same light paths for every estimator
        assert 0 < float(r["rel_rmse"]) < math.inf and 0 < float(r["rel_mse"]) < math.inf
        uses_points = r["estimator"] == "bp2d"
        assert (int(r["points"]) > 0) == uses_points
        assert (int(r["beams"]) > 0) == (not uses_points)
        assert int(r["dimension"]) == {"bb1d": 1, "bp2d": 2, "bb2d-beam": 2}[r["estimator"]]
    png = Image.open(tmp_path / "out" / "compare.png")
    scale = math.ceil(MIN_TILE / 8)
    assert png.size[0] == (1 + len(NAMES)) * 8 * scale and png.size[1] > 6 * scale
    assert (tmp_path / "out" / "reference.exr").exists()  # a rendered reference is kept


def test_images_are_the_renderers_and_a_given_reference_is_used(tiny, tmp_path):
    renderer = Renderer(tiny, CpuBackend(tiny, estimator="bb1d"))
    renderer.run(2)
    rows_md = run_compare(tiny, ["bb1d", "bb3d"], time_budget=None, passes=2,
                          reference=renderer.image, out_dir=tmp_path)
    rows = _read_csv(tmp_path / "compare.csv")
    assert float(rows[0]["rel_rmse"]) == 0.0  # the same passes, seeds and estimator
    assert float(rows[1]["rel_rmse"]) > 0.0
    assert not (tmp_path / "reference.exr").exists()
    assert "| bb3d | 3 | 2 |" in rows_md


def test_equal_time_runs_until_the_budget(tiny, tmp_path):
    run_compare(tiny, ["bb1d", "pp3d"], time_budget=0.0, passes=None, reference=None,
                out_dir=tmp_path, reference_passes=3)
    rows = _read_csv(tmp_path / "compare.csv")
    assert [int(r["passes"]) for r in rows] == [1, 1]  # stops after the pass crossing 0 s


def test_relative_errors():
    y = np.linspace(0.0, 2.0, 48).reshape(4, 4, 3)
    rel_rmse, rel_mse = relative_errors(2 * y, y)
    assert rel_rmse == pytest.approx(1.0)
    eps = (0.01 * y.mean()) ** 2
    assert rel_mse == pytest.approx(np.mean(y**2 / (y**2 + eps)))
    assert relative_errors(y, y) == (0.0, 0.0)


def test_bad_inputs_are_reported(tiny, tmp_path):
    with pytest.raises(BeamvizInputError, match=r"unknown 'bb4d'.*known: pp3d"):
        run_compare(tiny, ["bb1d", "bb4d"], time_budget=None, passes=1, reference=None,
                    out_dir=tmp_path)
    with pytest.raises(BeamvizInputError, match="reference image is 5×5"):
        run_compare(tiny, ["bb1d"], time_budget=None, passes=1,
                    reference=np.zeros((5, 5, 3)), out_dir=tmp_path)
    with pytest.raises(BeamvizInputError, match="--passes"):
        run_compare(tiny, ["bb1d"], time_budget=None, passes=0, reference=None,
                    out_dir=tmp_path)
    with pytest.raises(BeamvizInputError, match=r"pp3d, bb3d run on the CPU only.*bb1d, bp2d"):
        run_compare(tiny, ["bb1d", "pp3d", "bp2d", "bb3d"], time_budget=None, passes=1,
                    reference=None, out_dir=tmp_path, backend="gpu")
    with pytest.raises(BeamvizInputError, match="--backend metal"):
        run_compare(tiny, ["bb1d"], time_budget=None, passes=1, reference=None,
                    out_dir=tmp_path, backend="metal")
    assert not any(tmp_path.iterdir())  # refused before anything is rendered


def test_grid_media_are_refused_with_a_reason(tmp_path):
    prepared = prepare(load_scene(data_folder("scenes") / "smoke_shaft.toml"))
    with pytest.raises(BeamvizInputError, match="grid media"):
        run_compare(prepared, ["bb1d", "bb2d-beam"], time_budget=None, passes=1,
                    reference=None, out_dir=tmp_path)


def test_jitter_can_be_turned_off(tmp_path):
    jittered = prepare(fog_box(**{"film.width": 8, "film.height": 6,
                                  "render.beams_per_pass": 200, "render.jitter": True}))
    still = prepare(fog_box(**{"film.width": 8, "film.height": 6,
                               "render.beams_per_pass": 200, "render.jitter": False}))
    renderer = Renderer(still, CpuBackend(still, estimator="bb1d"))
    renderer.run(2)
    run_compare(jittered, ["bb1d"], time_budget=None, passes=2, reference=renderer.image,
                out_dir=tmp_path, jitter=False)
    assert float(_read_csv(tmp_path / "compare.csv")[0]["rel_rmse"]) == 0.0
    run_compare(jittered, ["bb1d"], time_budget=None, passes=2, reference=renderer.image,
                out_dir=tmp_path)
    assert float(_read_csv(tmp_path / "compare.csv")[0]["rel_rmse"]) > 0.0
