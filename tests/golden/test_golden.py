"""Golden images: each bundled scene marked `# test: compare` renders at 128² with a fixed seed
and pass count, and its linear EXR must match tests/golden/<scene>.exr.

Strict comparison holds on the reference driver (Mesa llvmpipe); elsewhere the render is
still made and sanity-checked. On failure, boosted difference images go to
tests/golden/_failures/. Regenerate with `pytest tests/golden --regenerate-goldens`.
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
from beamviz.render import Renderer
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


def _render(ctx, path: Path) -> np.ndarray:
    scene = load_scene(path)
    scene = replace(scene, film=replace(scene.film, width=SIZE, height=SIZE),
                    render=replace(scene.render, passes=PASSES, beams_per_pass=PATHS))
    prepared = prepare(scene)
    renderer = Renderer(prepared, GpuBackend(prepared, ctx))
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
        return  # another driver: the render above was sanity-checked only
    got = image.astype(np.float32)
    err = float(np.sqrt(np.mean((got - expected) ** 2)) / np.sqrt(np.mean(expected**2)))
    if err >= TOLERANCE:
        FAILURES.mkdir(exist_ok=True)
        diff = np.abs(got - expected)
        write_exr(FAILURES / f"{path.stem}.got.exr", got)
        write_png(FAILURES / f"{path.stem}.diff.png", diff / max(diff.max(), 1e-30))
        write_png(FAILURES / f"{path.stem}.got.png", got)
    assert err < TOLERANCE, f"{path.name}: relative RMSE {err:.2e} against {golden.name}"
