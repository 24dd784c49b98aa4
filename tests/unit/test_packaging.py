"""The wheel alone is enough: built from this checkout, installed into a fresh virtual
environment (no site packages of this one), it renders a bundled mesh scene and runs `info`
from a folder outside the repository. This is what catches a dependency the code needs but
pyproject.toml does not declare (scipy and charset-normalizer for trimesh's mesh loading
were such)."""

from __future__ import annotations

import os
import subprocess
import sys
import venv
from pathlib import Path

import pytest

from beamviz.output.exr import read_exr

REPO = Path(__file__).resolve().parents[2]
TIMEOUT_S = 600


def run(*args: str | Path, cwd: Path) -> subprocess.CompletedProcess[str]:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    proc = subprocess.run([str(a) for a in args], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=TIMEOUT_S, check=False)
    assert proc.returncode == 0, (args, proc.stdout[-2000:], proc.stderr[-2000:])
    return proc


@pytest.mark.slow
def test_wheel_in_a_fresh_venv_renders_a_bundled_mesh_scene(tmp_path: Path) -> None:
    run(sys.executable, "-m", "pip", "wheel", "--quiet", "--no-deps", "--wheel-dir",
        tmp_path / "dist", REPO, cwd=tmp_path)
    (wheel,) = (tmp_path / "dist").glob("beamviz-*.whl")
    env_dir = tmp_path / "venv"
    venv.create(env_dir, with_pip=True, system_site_packages=False)
    bin_dir = env_dir / ("Scripts" if os.name == "nt" else "bin")
    run(bin_dir / "python", "-m", "pip", "install", "--quiet", wheel, cwd=tmp_path)
    outside = tmp_path / "elsewhere"
    outside.mkdir()
    run(bin_dir / "beamviz", "render", "ocean", "-o", "ocean.exr", "--width", "16",
        "--height", "12", "--passes", "1", "--beams-per-pass", "200", "--quiet", cwd=outside)
    pixels, meta = read_exr(outside / "ocean.exr")
    assert pixels.shape == (12, 16, 3) and pixels.max() > 0
    assert meta["scene"].endswith("ocean.toml") and meta["complete"] == "yes"
    info = run(bin_dir / "beamviz", "info", "ocean", cwd=outside).stdout
    assert "photon beams" in info
