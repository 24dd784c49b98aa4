"""Fixtures of the viewer test tier (tests/viewer).

Most of the tier needs no display: the controller, camera control, script, font, overlay
layout and the worker are plain Python. The window tests run the real viewer in a child
process under a virtual X server (``xvfb-run -a python -m beamviz.viewer ...``), so its glfw
window context never meets the EGL context that the GPU tier keeps in the pytest process,
and the headless reference renders in a second child (``python -m tests.viewer.reference``).

- ``viewer``: returns ``run(script_lines, **options) -> ViewerRun`` (the save folder, the
  exit status and the output). It skips with a reason when ``xvfb-run`` is missing or no
  window with a GL 4.5 context opens -- and fails instead under BEAMVIZ_EXPECT_LLVMPIPE=1.
- ``reference``: returns ``render(view_json, passes=None) -> (H, W, 3) float64``, the
  headless ``Renderer(prepared, GpuBackend(prepared)).run(N)`` image of a saved view.
- Every test collected under this folder that uses either fixture is marked ``gpu``.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from beamviz.gpu.context import expect_gpu

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
SCENE = ROOT / "scenes" / "spotlight_fog.toml"
EXIT_NO_DISPLAY = 3  # beamviz.viewer.app.EXIT_NO_DISPLAY
TIMEOUT_S = 180

# Tiny films and few beams keep each window run to a few seconds on llvmpipe.
SMALL = {"width": 64, "height": 48, "beams_per_pass": 500}


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    for item in items:
        if item.path.is_relative_to(HERE) and {"viewer", "reference"} & set(
                getattr(item, "fixturenames", ())):
            item.add_marker(pytest.mark.gpu)


def _unavailable(reason: str) -> None:
    if expect_gpu():
        pytest.fail(f"BEAMVIZ_EXPECT_LLVMPIPE=1 but {reason}")
    pytest.skip(reason)


@dataclass
class ViewerRun:
    save_dir: Path
    returncode: int
    output: str

    def json(self, name: str) -> dict:
        return json.loads((self.save_dir / name).read_text())

    def saved(self) -> list[Path]:
        return sorted(self.save_dir.glob("*-view-*.exr"))


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(ROOT), env.get("PYTHONPATH")]))
    return env


@pytest.fixture
def viewer(tmp_path: Path) -> Callable[..., ViewerRun]:
    xvfb = shutil.which("xvfb-run")
    if xvfb is None:
        _unavailable("xvfb-run is not installed (apt-get install xvfb) so no window can open")

    counter = iter(range(1, 1000))

    def run(script: list[dict], *, scene: Path = SCENE, expect_rc: int | None = 0,
            **options: object) -> ViewerRun:
        n = next(counter)
        save_dir = tmp_path / f"run{n}"
        save_dir.mkdir()
        script_path = tmp_path / f"script{n}.jsonl"
        script_path.write_text("".join(json.dumps(e) + "\n" for e in script))
        args = [xvfb, "-a", "-s", "-screen 0 1280x1024x24", sys.executable, "-m",
                "beamviz.viewer", str(scene), "--script", str(script_path),
                "--out-dir", str(save_dir)]
        for key, value in {**SMALL, **options}.items():
            if value is not None:
                args += [f"--{key.replace('_', '-')}", str(value)]
        try:
            done = subprocess.run(args, capture_output=True, text=True, timeout=TIMEOUT_S,
                                  cwd=ROOT, env=_env())
        except subprocess.TimeoutExpired as err:
            pytest.fail(f"the viewer did not quit within {TIMEOUT_S} s: {err.stderr!r}")
        output = done.stdout + done.stderr
        if done.returncode == EXIT_NO_DISPLAY:
            _unavailable(f"the viewer could not open a window: {output.strip()}")
        if expect_rc is not None:
            assert done.returncode == expect_rc, output
        return ViewerRun(save_dir, done.returncode, output)

    return run


@pytest.fixture
def reference(tmp_path: Path) -> Callable[..., np.ndarray]:
    from beamviz.gpu.context import probe

    available, reason = probe()
    if not available:
        _unavailable(f"no headless GL 4.5 context for the reference render: {reason}")

    def render(view_json: Path, passes: int | None = None) -> np.ndarray:
        out = tmp_path / f"reference-{view_json.stem}.npy"
        args = [sys.executable, "-m", "tests.viewer.reference", str(view_json), str(out)]
        if passes is not None:
            args += ["--passes", str(passes)]
        done = subprocess.run(args, capture_output=True, text=True, timeout=TIMEOUT_S, cwd=ROOT,
                              env=_env())
        assert done.returncode == 0, done.stdout + done.stderr
        return np.load(out)

    return render
