"""Where the product's data folders (shaders/, scenes/) live: the repository's top level in a
checkout, or the copies packaged in the wheel as beamviz/_shaders and beamviz/_scenes; and
the bundled scenes by name."""

from __future__ import annotations

import importlib.resources
from pathlib import Path

_CHECKOUT = Path(__file__).resolve().parents[1]


def data_folder(name: str) -> Path:
    """The folder `name` ("shaders" or "scenes")."""
    checkout = _CHECKOUT / name
    if checkout.is_dir() and (_CHECKOUT / "pyproject.toml").is_file():
        return checkout
    packaged = importlib.resources.files("beamviz") / f"_{name}"
    if isinstance(packaged, Path) and packaged.is_dir():
        return packaged
    raise FileNotFoundError(f"beamviz data folder {name!r} not found (looked in {checkout} "
                            f"and the installed package); reinstall beamviz")


def bundled_scenes() -> dict[str, Path]:
    """The bundled scenes by name (the file stem), in name order."""
    return {path.stem: path for path in sorted(data_folder("scenes").glob("*.toml"))}


def scene_summary(path: Path) -> str:
    """The first sentence of a scene file's leading comment, without its "name: " prefix."""
    words: list[str] = []
    for line in path.read_text().splitlines():
        if not line.startswith("#"):
            break
        text = line.lstrip("#").strip()
        if text.startswith("test:"):
            continue
        if not text:
            if words:
                break
            continue
        words.append(text)
    summary = " ".join(words)
    summary = summary.removeprefix(f"{path.stem}: ")
    end = summary.find(". ")
    return summary if end < 0 else summary[:end + 1]


def find_scene(name: str) -> Path:
    """`name` as a scene file: a path when one exists there (it wins), else the bundled scene
    of that name (with or without .toml). A bare name that is neither raises
    FileNotFoundError naming the bundled scenes; any other path is returned as it is, for
    the loader to report."""
    path = Path(name)
    if path.exists() or path.parent != Path("."):
        return path
    scenes = bundled_scenes()
    stem = path.stem if path.suffix == ".toml" else name
    if stem in scenes:
        return scenes[stem]
    if path.suffix:
        return path
    raise FileNotFoundError(f"{name}: no such scene file, and no bundled scene of that name "
                            f"(bundled: {', '.join(scenes)}; `beamviz scenes` lists them)")
