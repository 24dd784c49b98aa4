"""Imports point down the layers: every module of beamviz imports only from its own layer or
from layers below it (module-level and function-level imports alike, read with `ast`).

The order, lowest first, is the one README's "How it is built" draws: shared leaves (errors,
numerics, the ray engine, the progress bar), the scene, what is derived from a scene
(plans, beam records, schedules, files), the light transport physics, the transmittance
maps, the CPU estimators, the CPU camera trace and the specular camera paths, the GPU
half, the two backends (siblings), the renderer, the tools built on the renderer, and the
command line on top.
"""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[2] / "beamviz"
LAYERS = (
    ("beamviz", "beamviz.errors", "beamviz.numerics", "beamviz.resources", "beamviz.raycast",
     "beamviz.progress"),
    ("beamviz.scene",),
    ("beamviz.tracing", "beamviz.plan", "beamviz.budget", "beamviz.beams",
     "beamviz.progressive", "beamviz.output", "beamviz.checkpoint"),
    ("beamviz.shoot",),
    ("beamviz.hetero",),
    ("beamviz.estimators",),
    ("beamviz.camera_paths", "beamviz.camera_trace"),
    ("beamviz.gpu",),
    ("beamviz.render_cpu", "beamviz.render_gpu"),
    ("beamviz.render",),
    ("beamviz.compare", "beamviz.bench", "beamviz.accuracy", "beamviz.cluster",
     "beamviz.viewer", "beamviz.render_job"),
    ("beamviz.cli",),
)
ENTRY_POINTS = {"beamviz.viewer.__main__"}  # `python -m` shims of the command line


def module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def layer_of(module: str) -> int:
    best = None
    for index, names in enumerate(LAYERS):
        for name in names:
            inside = module == name or (name != "beamviz" and module.startswith(name + "."))
            if inside and (
                    best is None or len(name) > len(best[1])):
                best = (index, name)
    assert best is not None, f"{module} is in no layer: add it to LAYERS"
    return best[0]


def imports_of(path: Path) -> set[str]:
    found = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found.add(node.module)
        elif isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
    return {name for name in found if name == "beamviz" or name.startswith("beamviz.")}


def test_every_import_points_down_the_layers() -> None:
    upward = []
    for path in sorted(PACKAGE.rglob("*.py")):
        module = module_name(path)
        if module in ENTRY_POINTS:
            continue
        for imported in imports_of(path):
            if layer_of(imported) > layer_of(module):
                upward.append(f"{module} imports {imported}")
    assert not upward, "\n".join(upward)


def test_the_two_backends_are_siblings() -> None:
    """Neither backend is built on the other: what both need (the CPU camera trace, the
    specular camera paths) lies below them."""
    for one, other in (("render_cpu", "render_gpu"), ("render_gpu", "render_cpu")):
        assert f"beamviz.{other}" not in imports_of(PACKAGE / f"{one}.py"), one


def test_the_check_sees_an_upward_import(tmp_path: Path) -> None:
    """The checker itself: an import from the scene layer of the renderer is caught."""
    probe = tmp_path / "probe.py"
    probe.write_text("def f():\n    from beamviz.render import Renderer\n", encoding="utf-8")
    assert imports_of(probe) == {"beamviz.render"}
    assert layer_of("beamviz.render") > layer_of("beamviz.scene.prepare")
