"""Golden images: each bundled scene marked `# test: compare` renders at 128² with a fixed seed
and pass count, and its linear EXR must match tests/golden/<scene>.exr.

Strict comparison holds on the reference driver (Mesa llvmpipe); elsewhere the render is
still made and sanity-checked, and the comparison is skipped with the driver's name. On
failure, boosted difference images go to tests/golden/_failures/. Regenerate with
`pytest tests/golden --regenerate-goldens`.

A golden regenerated from a wrong renderer would agree with that renderer, so each compared
scene is also anchored to an independent answer: the float64 CPU reference backend renders
it with the same seed, passes and light paths (hence the same beams), and the GPU's 8×8-pixel
block means must agree with it. The CPU's Beam×Beam 1D is all-pairs, 4 s (spotlight_fog) and
7 s (smoke_shaft) at 64², four times that at 128², so the anchor renders both backends at
ANCHOR_SIZE = 64.
"""

from __future__ import annotations

import re
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from beamviz.gpu.context import renderer_info
from beamviz.output.exr import read_exr, write_exr
from beamviz.output.png import write_png
from beamviz.render import Renderer, make_backend
from beamviz.render_gpu import GpuBackend
from beamviz.scene.load import load_scene
from beamviz.scene.prepare import prepare

ROOT = Path(__file__).resolve().parents[2]
GOLDEN = Path(__file__).resolve().parent
FAILURES = GOLDEN / "_failures"
MODES = ("off", "run", "compare")
SIZE, PASSES, PATHS = 128, 4, 2000
TOLERANCE = 1e-3  # relative RMSE: same driver, same beams; only float32 blend order differs


def declared_mode(path: Path) -> str:
    match = re.search(r"^# test: (\w+)\s*$", path.read_text(), re.MULTILINE)
    return match.group(1) if match else ""


SCENES = sorted((ROOT / "scenes").glob("*.toml"))


def test_every_scene_declares_a_declared_mode():
    assert SCENES
    for path in SCENES:
        assert declared_mode(path) in MODES, f"{path.name}: add a '# test: off|run|compare' line"
        if declared_mode(path) == "compare":
            assert (GOLDEN / f"{path.stem}.exr").is_file(), f"{path.name}: no golden EXR"


def _render(ctx, path: Path, size: int = SIZE, backend: str = "gpu") -> np.ndarray:
    scene = load_scene(path)
    scene = replace(scene, film=replace(scene.film, width=size, height=size),
                    render=replace(scene.render, passes=PASSES, beams_per_pass=PATHS))
    prepared = prepare(scene)
    renderer = Renderer(prepared, GpuBackend(prepared, ctx) if backend == "gpu"
                        else make_backend(prepared, "cpu"))
    try:
        renderer.run(PASSES)
    finally:
        renderer.close()
    return renderer.image


@pytest.mark.slow
@pytest.mark.parametrize("path", [p for p in SCENES if declared_mode(p) in ("run", "compare")],
                         ids=lambda p: p.stem)
def test_scene(gpu_ctx, path, request):
    image = _render(gpu_ctx, path)
    assert np.all(np.isfinite(image)) and np.all(image >= 0) and image.max() > 0
    if declared_mode(path) != "compare":
        return
    golden = GOLDEN / f"{path.stem}.exr"
    reference_driver = "llvmpipe" in renderer_info(gpu_ctx)
    if request.config.getoption("--regenerate-goldens"):
        if not reference_driver:
            pytest.fail("goldens are only regenerated on Mesa llvmpipe")
        write_exr(golden, image, {"scene": path.name, "passes": PASSES, "size": SIZE})
        return
    assert golden.is_file(), f"no golden for {path.name}: run with --regenerate-goldens"
    expected, _ = read_exr(golden)
    if not reference_driver:
        pytest.skip(f"strict comparison only on Mesa llvmpipe, not {renderer_info(gpu_ctx)!r} "
                    "(the render above was sanity-checked)")
    got = image.astype(np.float32)
    err = float(np.sqrt(np.mean((got - expected) ** 2)) / np.sqrt(np.mean(expected**2)))
    if err >= TOLERANCE:
        FAILURES.mkdir(exist_ok=True)
        diff = np.abs(got - expected)
        write_exr(FAILURES / f"{path.stem}.got.exr", got)
        write_png(FAILURES / f"{path.stem}.diff.png", diff / max(diff.max(), 1e-30))
        write_png(FAILURES / f"{path.stem}.got.png", got)
    assert err < TOLERANCE, f"{path.name}: relative RMSE {err:.2e} against {golden.name}"


ANCHOR_SIZE, ANCHOR_BLOCK = 64, 8
# Bounds on |GPU − CPU| of the 8×8-pixel block means, relative to the CPU's: (median over
# blocks, sum over blocks / sum of the CPU's blocks, worst block).
# - spotlight_fog (homogeneous fog): the GPU sums in float32 what the CPU sums in float64,
#   and a pixel holds up to ~10^3 beam fragments, so rounding leaves ~sqrt(10^3)·6e-8 ≈ 2e-6
#   (measured median 4e-8): median < 1e-5. A few pixels on shadow edges are decided
#   differently by the GPU's shadow map and the CPU's shadow ray (at 64², 4 of 4096 pixels,
#   one by 28 %); one such pixel moves its block by up to 1/64 of its value, so the worst
#   block may differ by 1e-2 (measured 6.7e-3), the whole image by 1e-3 (measured 3.1e-4).
# - smoke_shaft (density grid): the GPU's camera rays take their transmittance from the
#   low-resolution progressive deep shadow map where the CPU ray marches the grid, an
#   approximation of 0.8–3.7 % per pixel (tests/gpu/test_hetero_gpu.py); measured here 0.42 %
#   median, 0.49 % overall and 2.3 % in the worst block: bounds of about twice those.
ANCHOR_BOUNDS = {"spotlight_fog": (1e-5, 1e-3, 1e-2), "smoke_shaft": (1e-2, 1e-2, 5e-2)}


def _blocks(image: np.ndarray) -> np.ndarray:
    n = ANCHOR_SIZE // ANCHOR_BLOCK
    return image.reshape(n, ANCHOR_BLOCK, n, ANCHOR_BLOCK, 3).mean(axis=(1, 3))


@pytest.mark.slow
@pytest.mark.parametrize("path", [p for p in SCENES if declared_mode(p) == "compare"],
                         ids=lambda p: p.stem)
def test_scene_agrees_with_the_cpu_reference(gpu_ctx, path):
    assert path.stem in ANCHOR_BOUNDS, f"{path.name}: give it anchor bounds"
    if "llvmpipe" not in renderer_info(gpu_ctx):
        pytest.skip(f"bounds measured on Mesa llvmpipe, not {renderer_info(gpu_ctx)!r}")
    gpu = _blocks(_render(gpu_ctx, path, ANCHOR_SIZE, "gpu"))
    cpu = _blocks(_render(gpu_ctx, path, ANCHOR_SIZE, "cpu"))
    assert np.all(cpu > 0), "a dark block: its relative error says nothing"
    rel = np.abs(gpu - cpu) / cpu
    median, overall, worst = ANCHOR_BOUNDS[path.stem]
    measured = (float(np.median(rel)), float(np.abs(gpu - cpu).sum() / cpu.sum()),
                float(rel.max()))
    assert measured[0] < median and measured[1] < overall and measured[2] < worst, (
        f"{path.name}: block means against the CPU reference (median, overall, worst) "
        f"{measured}, bounds {ANCHOR_BOUNDS[path.stem]}")
