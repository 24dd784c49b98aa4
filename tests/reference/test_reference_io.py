"""`make_reference` (render, cache by scene hash, write the reference and its halves) and
`run_converge` (CSV, plots, time-to-error table) end to end on a tiny scene file."""

from __future__ import annotations

import csv
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from beamviz.accuracy import reference as reference_module
from beamviz.accuracy.converge import parse_vary, run_converge
from beamviz.accuracy.mitsuba_scene import UnsupportedFeatureError
from beamviz.accuracy.reference import half_paths, load_reference, make_reference, save_reference
from beamviz.errors import BeamvizInputError

SCENE = """
[film]
width = 16
height = 12

[camera]
position = [0.0, 0.5, 4.0]
look_at = [0.0, 0.3, 0.0]
fov = 45

[render]
beams_per_pass = 1000
radius = 0.05
max_bounces = 0
seed = 2

[[light]]
type = "spot"
position = [0.3, 2.5, 0.2]
direction = [-0.1, -1.0, 0.0]
cone_angle = 25
power = [30.0, 25.0, 20.0]

[[medium]]
name = "fog"
type = "homogeneous"
sigma_a = 0.05
sigma_s = [0.5, 0.4, 0.3]
g = 0.5
box = { min = [-1.0, -1.0, -1.0], max = [1.0, 1.5, 1.0] }

[[shape]]
type = "quad"
center = [0.0, -0.8, 0.0]
normal = [0.0, 1.0, 0.0]
size = [1.8, 1.8]
"""

DIRECTIONAL = """
[[light]]
type = "directional"
direction = [0.0, -1.0, 0.0]
irradiance = 1.0
aperture = { center = [0.0, 2.0, 0.0], radius = 0.5 }
"""


@pytest.fixture
def scene_file(tmp_path: Path) -> Path:
    path = tmp_path / "tiny.toml"
    path.write_text(SCENE)
    return path


def test_make_reference_writes_halves_and_uses_the_cache(mi, scene_file, tmp_path,
                                                         monkeypatch):
    cache = tmp_path / "cache"
    out = make_reference(scene_file, spp=128, out=tmp_path / "ref.exr", cache_dir=cache)
    assert out == tmp_path / "ref.exr"
    ref = load_reference(out)
    assert ref.image.shape == (12, 16, 3) and ref.spp == 128
    assert all(p.is_file() for p in half_paths(out))
    np.testing.assert_allclose(ref.image, 0.5 * (ref.half_a + ref.half_b), rtol=1e-6,
                               atol=1e-9)
    assert 0.0 < ref.noise_rel_rmse() < 0.5
    assert len(list(cache.glob("*.exr"))) == 3  # the reference and its two halves

    # The same scene (other beamviz settings) comes from the cache: nothing is rendered.
    scene_file.write_text(SCENE.replace("radius = 0.05", "radius = 0.2"))

    def no_render(*args, **kwargs):
        raise AssertionError("rendered again instead of using the cache")

    monkeypatch.setattr(reference_module, "render_spec", no_render)
    again = load_reference(make_reference(scene_file, spp=128, out=tmp_path / "again.exr",
                                          cache_dir=cache))
    np.testing.assert_array_equal(again.image, ref.image)

    # Notes written by an older converter are replaced by today's (the image still holds).
    (cached,) = [p for p in cache.glob("*.exr") if ".half-" not in p.name]
    save_reference(replace(load_reference(cached), notes=("an outdated note",)), cached)
    fresh = load_reference(make_reference(scene_file, spp=128, out=tmp_path / "fresh.exr",
                                          cache_dir=cache))
    assert fresh.notes == () and fresh.fingerprint == ref.fingerprint


def test_make_reference_refuses_unmappable_scenes_in_one_line(mi, scene_file, tmp_path):
    scene_file.write_text(SCENE + DIRECTIONAL)
    with pytest.raises(UnsupportedFeatureError) as err:
        make_reference(scene_file, spp=16, out=tmp_path / "ref.exr", cache_dir=tmp_path)
    assert "light[1]: a directional light" in str(err.value)
    assert "\n" not in str(err.value)
    with pytest.raises(BeamvizInputError, match=r"must be written as \.exr"):
        make_reference(scene_file, spp=16, out=tmp_path / "ref.png")


def test_run_converge_writes_csv_plots_and_table(mi, scene_file, tmp_path):
    ref = make_reference(scene_file, spp=256, out=tmp_path / "ref.exr",
                         cache_dir=tmp_path / "cache")
    out = tmp_path / "run"
    text = run_converge(scene_file, reference=ref, time_budget=0.6,
                        vary={"alpha": ["0.8", "1.0"]}, roi="medium", out_dir=out,
                        backend="cpu", max_passes=12, repeats=2, block=2)
    assert (out / "summary.md").read_text() == text
    assert "| alpha=0.8 | cpu |" in text and "| alpha=1.0 | cpu |" in text
    assert "t(10 %)" in text and "t(2 %)" in text and "Region of interest" in text
    assert "rendered 2 times" in text and "2×2-pixel block means" in text
    assert (out / "converge_alpha.png").stat().st_size > 1000
    assert (out / "final_alpha_0.8.exr").is_file()
    with open(out / "converge.csv") as f:
        rows = list(csv.DictReader(f))
    assert {r["value"] for r in rows} == {"0.8", "1.0"}
    assert {r["run"] for r in rows} == {"0", "1", "mean"}
    first = [r for r in rows if r["value"] == "0.8" and r["run"] == "mean"]
    assert [int(r["pass"]) for r in first] == list(range(1, len(first) + 1))
    seconds = [float(r["seconds"]) for r in first]
    assert seconds == sorted(seconds) and seconds[0] > 0
    for r in rows:
        assert float(r["rel_rmse"]) > 0 and float(r["roi_rel_rmse"]) > 0
        assert float(r["noise_rel_rmse"]) > 0


def test_parse_vary_checks_keys_and_values():
    assert parse_vary({"alpha": ["0.5", 1], "beams_per_pass": ["100"]}) == {
        "alpha": [0.5, 1.0], "beams_per_pass": [100]}
    with pytest.raises(BeamvizInputError, match="cannot vary this"):
        parse_vary({"max_bounces": [1]})
    with pytest.raises(BeamvizInputError, match="out of range"):
        parse_vary({"alpha": [1.5]})
    assert parse_vary({"dsm_resolution": ["16", "64"], "surface_alpha": ["0.75"]}) == {
        "dsm_resolution": [16, 64], "surface_alpha": [0.75]}
    with pytest.raises(BeamvizInputError, match="out of range"):
        parse_vary({"dsm_slices": [0]})
    with pytest.raises(BeamvizInputError, match="unknown estimator"):
        parse_vary({"estimator": ["nope"]})


def test_run_converge_refuses_an_estimator_its_backend_cannot_draw(scene_file, tmp_path):
    """One backend policy: a CPU-only estimator on the GPU backend is refused before any
    work, not silently rendered on the CPU."""
    ref = tmp_path / "ref.exr"
    with pytest.raises(BeamvizInputError, match=r"estimator=pp3d.*no GPU implementation"):
        run_converge(scene_file, reference=ref, time_budget=1.0,
                     vary={"estimator": ["bb1d", "pp3d"]}, roi=None, out_dir=tmp_path / "o",
                     backend="gpu")
    assert not (tmp_path / "o").exists()
