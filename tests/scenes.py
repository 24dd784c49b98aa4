"""Small scenes built from dicts for tests (no files needed)."""

from __future__ import annotations

import copy
from typing import Any

from beamviz.scene.load import scene_from_dict
from beamviz.scene.model import Scene

FOG_BOX: dict[str, Any] = {
    "film": {"width": 16, "height": 16},
    "camera": {"position": [0.0, 0.0, 3.0], "look_at": [0.0, 0.0, 0.0], "fov": 40},
    "render": {"passes": 8, "beams_per_pass": 2000, "radius": 0.05, "alpha": 0.8,
               "max_bounces": 0, "seed": 7, "jitter": False},
    "light": [{"type": "point", "position": [0.0, 0.0, 0.0], "power": [10.0, 10.0, 10.0]}],
    "medium": [{"name": "fog", "type": "homogeneous", "sigma_a": [0.1, 0.1, 0.1],
                "sigma_s": [0.4, 0.4, 0.4], "g": 0.0,
                "box": {"min": [-4.0, -4.0, -4.0], "max": [4.0, 4.0, 4.0]}}],
}


def with_changes(base: dict[str, Any], **changes: Any) -> dict[str, Any]:
    """A deep copy of `base` with dotted-path changes (``**{"render.seed": 4}``, list items
    by index: ``"light.0.power"``); a value of `...` deletes the key."""
    data = copy.deepcopy(base)
    for path, value in changes.items():
        node: Any = data
        *parents, last = path.split(".")
        for p in parents:
            node = node[int(p)] if isinstance(node, list) else node[p]
        if value is ...:
            del node[int(last) if isinstance(node, list) else last]
        elif isinstance(node, list):
            node[int(last)] = value
        else:
            node[last] = value
    return data


def build(base: dict[str, Any], **changes: Any) -> Scene:
    """`base` with dotted-path changes (`with_changes`) as a Scene."""
    return scene_from_dict(with_changes(base, **changes))


def fog_box(**overrides: Any) -> Scene:
    """The FOG_BOX dict with dotted overrides, e.g. fog_box(**{"medium.0.g": 0.5})."""
    return build(FOG_BOX, **overrides)
