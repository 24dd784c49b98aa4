"""Grid-medium test scenes (built in code; density files go to a given folder)."""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np

from beamviz.scene.load import scene_from_dict

BASE = {
    "film": {"width": 24, "height": 24},
    "camera": {"position": [0.0, 0.5, 3.5], "look_at": [0.0, 0.5, 0.0], "fov": 40},
    "render": {"beams_per_pass": 3000, "radius": 0.03, "max_bounces": 0, "seed": 2,
               "jitter": False},
    "light": [{"type": "point", "position": [0.3, 0.9, 0.2], "power": [10.0, 10.0, 10.0]}],
    "medium": [{"name": "m", "type": "homogeneous", "sigma_a": [0.2, 0.3, 0.4],
                "sigma_s": [0.8, 0.7, 0.6], "box": {"min": [-1, 0, -1], "max": [1, 2, 1]}}],
}


def homogeneous_scene(folder: Path, **render):
    data = copy.deepcopy(BASE)
    data["render"].update(render)
    return scene_from_dict(data, base_dir=folder)


def constant_grid_scene(folder: Path, **render):
    np.save(folder / "ones.npy", np.ones((6, 7, 8), np.float32))
    data = copy.deepcopy(BASE)
    data["render"].update(render)
    data["medium"][0].update(type="grid", file="ones.npy")
    return scene_from_dict(data, base_dir=folder)


def smoke_scene(folder: Path, **render):
    data = copy.deepcopy(BASE)
    data["render"].update(render)
    data["medium"][0].update(type="grid", sigma_a=[0.5, 0.5, 0.5], sigma_s=[2.5, 2.5, 2.5],
                             noise={"seed": 3, "resolution": [16, 16, 16], "frequency": 3.0})
    return scene_from_dict(data, base_dir=folder)
