"""Every bundled scene (scenes/*.toml) loads, prepares and renders a few tiny passes on the CPU
reference backend with a finite, non-negative, non-black image; each scene file says what
it shows; the generated meshes are the generator's current output.

The renders are deliberately tiny (≤ 48 px wide, ≤ 500 light paths, 2 passes): they check
that a scene works end to end, not what it looks like (tests/golden does that on the GPU).
"""

from __future__ import annotations

import importlib.util
import re
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from beamviz.render import Renderer
from beamviz.render_cpu import CpuBackend
from beamviz.scene.geometry import any_perpendicular
from beamviz.scene.load import load_scene
from beamviz.scene.prepare import LIGHT_DIRECTIONAL, prepare

ROOT = Path(__file__).resolve().parents[2]
SCENES = sorted((ROOT / "scenes").glob("*.toml"))
MESHES = ROOT / "scenes" / "meshes"
WIDTH, PATHS, PASSES = 48, 500, 2
MAX_MESH_BYTES = 200_000

# The scenes of issue #8, on top of the original two.
ISSUE_SCENES = ("bumpy_sphere", "lighthouse", "underwater", "cars", "cars_smoke",
                "flashlights", "disco", "ocean")


def test_issue_scenes_are_bundled():
    names = {p.stem for p in SCENES}
    assert set(ISSUE_SCENES) <= names, f"missing: {sorted(set(ISSUE_SCENES) - names)}"


@pytest.mark.parametrize("path", SCENES, ids=lambda p: p.stem)
def test_scene_file_header(path):
    lines = path.read_text(encoding="utf-8").splitlines()
    assert re.fullmatch(r"# test: (off|run|compare)", lines[0]), \
        f"{path.name}: the first line must be '# test: off|run|compare'"
    header = []
    for line in lines[1:]:
        if not line.startswith("#"):
            break
        header.append(line[1:].strip())
    text = " ".join(header)
    assert text.startswith(f"{path.stem}:"), \
        f"{path.name}: the header comment must start with '# {path.stem}: ...'"
    assert len(text) > 120, f"{path.name}: the header comment must say what the scene shows"
    if path.stem in ISSUE_SCENES:
        assert "# test: run" == lines[0], f"{path.name}: new scenes use '# test: run'"
        assert "What it shows" in text, f"{path.name}: say what the scene shows"
        assert "Intended settings" in text, f"{path.name}: give the intended settings"


def _tiny(path: Path):
    scene = load_scene(path)
    film = scene.film
    height = max(1, round(WIDTH * film.height / film.width))
    return replace(scene, film=replace(film, width=WIDTH, height=height),
                   render=replace(scene.render, passes=PASSES,
                                  beams_per_pass=min(PATHS, scene.render.beams_per_pass)))


@pytest.mark.parametrize("path", SCENES, ids=lambda p: p.stem)
def test_scene_renders_on_cpu(path):
    prepared = prepare(_tiny(path))
    assert prepared.camera.width <= WIDTH and prepared.settings.beams_per_pass <= PATHS
    renderer = Renderer(prepared, CpuBackend(prepared))
    try:
        assert renderer.run(PASSES) == PASSES
    finally:
        renderer.close()
    image = renderer.image
    assert image.shape == (prepared.camera.height, prepared.camera.width, 3)
    assert np.all(np.isfinite(image)), f"{path.name}: non-finite pixels"
    assert np.all(image >= 0), f"{path.name}: negative radiance"
    assert image.max() > 0, f"{path.name}: black image"
    c = renderer.counters.values
    assert c["Firewall/non-finite pixels dropped"] == 0
    assert c["Shooter/non-finite beams dropped"] == 0


@pytest.mark.parametrize("path", SCENES, ids=lambda p: p.stem)
def test_lights_start_in_one_medium(path):
    """A directional light's paths all start in the medium at its aperture centre, so the
    whole disk must lie in that medium (not straddle a medium box or a water surface)."""
    prepared = prepare(load_scene(path))
    lights = prepared.lights
    for i in np.flatnonzero(lights.kind == LIGHT_DIRECTIONAL):
        n = lights.direction[i]
        u = any_perpendicular(n)
        v = np.cross(n, u)
        a = np.linspace(0.0, 2 * np.pi, 48, endpoint=False)[:, None]
        rim = np.concatenate([lights.position[i] + s * lights.aperture_radius[i]
                              * (np.cos(a) * u + np.sin(a) * v) for s in (0.5, 1.0)])
        media = prepared.medium_at(rim)
        assert np.all(media == lights.medium[i]), \
            f"{path.name}: light[{i}]'s aperture disk straddles a medium boundary"


def _generator():
    spec = importlib.util.spec_from_file_location("make_meshes",
                                                  ROOT / "scripts" / "make_meshes.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_meshes_are_the_generators_output():
    """scenes/meshes/ holds exactly what scripts/make_meshes.py writes (deterministic), each
    file small, every mesh a scene uses is generated."""
    gen = _generator()
    assert gen.main(["--check"]) == 0, "scenes/meshes/ is stale: run scripts/make_meshes.py"
    on_disk = {p.name for p in MESHES.glob("*") if p.is_file()}
    assert on_disk == set(gen.MESHES), f"unexpected files in scenes/meshes: {on_disk}"
    for name in on_disk:
        assert (MESHES / name).stat().st_size < MAX_MESH_BYTES, name
    used = set()
    for path in SCENES:
        used |= {Path(f).name for f in re.findall(r'^file = "meshes/([^"]+)"',
                                                   path.read_text(), re.MULTILINE)}
    assert used <= on_disk
