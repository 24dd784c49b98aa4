"""Where the product's data folders (shaders/, scenes/) live: the repository's top level in a
checkout, or the copies packaged in the wheel as beamviz/_shaders and beamviz/_scenes."""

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
