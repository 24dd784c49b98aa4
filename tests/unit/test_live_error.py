"""`beamviz render --reference`: the error it prints is the relative RMSE of the written image
against the reference file, computed here independently from the two EXRs."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from beamviz.accuracy import metrics
from beamviz.accuracy.reference import Reference, save_reference
from beamviz.output.exr import read_exr
from tests.unit.test_cli_errors import SPOTLIGHT_FOG, assert_clean_error, run_cli

SMALL = ["--width", "16", "--height", "12", "--beams-per-pass", "300", "--backend", "cpu",
         "--quiet"]


def _render(work: Path, name: str, seed: int, passes: int, *extra: str):
    out = work / f"{name}.exr"
    proc = run_cli("render", SPOTLIGHT_FOG, "-o", out, *SMALL, "--seed", str(seed),
                   "--passes", str(passes), *extra, cwd=work)
    assert proc.returncode == 0, proc.stderr
    return out, proc.stderr


def _percents(line: str) -> list[float]:
    return [float(v) for v in re.findall(r"([0-9.]+) %", line)]


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> Path:
    work = tmp_path_factory.mktemp("live")
    return _render(work, "reference", seed=1, passes=6)[0]


def test_printed_error_is_the_written_images_error(reference: Path, tmp_path: Path) -> None:
    out, log = _render(tmp_path, "run", 2, 4, "--reference", str(reference), "--roi",
                       "4,2,12,10")
    ref, image = read_exr(reference)[0], read_exr(out)[0]
    full = metrics.rel_rmse(image, ref)
    box = metrics.rel_rmse(image, ref, metrics.parse_roi("4,2,12,10", image.shape[:2]))
    final = next(line for line in log.splitlines() if "error after 4 passes" in line)
    assert _percents(final) == pytest.approx([100 * full, 100 * box], abs=0.006)
    # Live lines at passes 1, 2, 4 (log-spaced), each its own running image's error.
    passes = [int(m) for m in re.findall(r"pass (\d+): rel RMSE", log)]
    assert passes == [1, 2, 4]
    assert full > 0.01  # a different seed: the test would see a broken comparison


def test_same_seed_and_passes_give_zero_error(reference: Path, tmp_path: Path) -> None:
    _, log = _render(tmp_path, "again", 1, 6, "--reference", str(reference))
    final = next(line for line in log.splitlines() if "error after 6 passes" in line)
    assert _percents(final) == [0.0]
    first = next(line for line in log.splitlines() if "pass 1:" in line)
    assert _percents(first)[0] > 1.0  # pass 1 alone is far from the 6-pass mean


def test_reference_noise_from_its_halves(reference: Path, tmp_path: Path) -> None:
    image = read_exr(reference)[0].astype(np.float64)
    rng = np.random.default_rng(3)
    wobble = 0.05 * image * rng.standard_normal(image.shape)
    with_halves = save_reference(Reference(image, image + wobble, image - wobble, 2, 1.0, "",
                                           ""), tmp_path / "halved.exr")
    out, log = _render(tmp_path, "run", 2, 2, "--reference", str(with_halves))
    final = next(line for line in log.splitlines() if "error after 2 passes" in line)
    rmse, corrected, noise = _percents(final)
    ref = read_exr(with_halves)[0]
    variance = metrics.pixel_variance_from_halves(image + wobble, image - wobble)
    assert noise == pytest.approx(100 * np.sqrt(np.sum(variance) / np.sum(ref.astype(float)
                                                                          ** 2)), abs=0.006)
    assert corrected < rmse
    assert rmse == pytest.approx(100 * metrics.rel_rmse(read_exr(out)[0], ref), abs=0.006)


@pytest.mark.parametrize("with_reference, args, phrases", [
    (True, ["--width", "8"], ["--reference", "16×12 pixels, the render is 8×12"]),
    (True, ["--roi", "0,0,99,4"], ["--roi 0,0,99,4", "x1 ≤ 16"]),
    (False, ["--roi", "medium"], ["--roi medium", "needs --reference"]),
])
def test_bad_reference_arguments_exit_2(reference: Path, tmp_path: Path, with_reference, args,
                                        phrases):
    out = tmp_path / "out.exr"
    extra = (["--reference", str(reference)] if with_reference else []) + args
    proc = run_cli("render", SPOTLIGHT_FOG, "-o", out, *SMALL, "--passes", "1", *extra,
                   cwd=tmp_path)
    assert_clean_error(proc, *phrases)
    assert not out.exists()
