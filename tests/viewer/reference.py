"""``python -m tests.viewer.reference VIEW.json OUT.npy [--passes N]``: the headless render of
a view the viewer saved, for the window tests to compare with.

It reads only the scene file and the camera, film and settings the view's JSON records, and
renders them exactly as ``beamviz render`` does: ``Renderer(prepared,
GpuBackend(prepared)).run(N)`` (a headless EGL context; no viewer code is imported).
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

from beamviz.render import Renderer
from beamviz.render_gpu import GpuBackend
from beamviz.scene import model as m
from beamviz.scene.load import load_scene
from beamviz.scene.prepare import prepare


def scene_of_view(view: dict) -> m.Scene:
    scene = load_scene(view["scene"])
    cam = view["camera"]
    camera = m.Camera(position=tuple(cam["position"]), look_at=tuple(cam["look_at"]),
                      up=tuple(cam["up"]), fov=cam["fov"])
    return replace(scene, camera=camera, film=m.Film(**view["film"]),
                   render=replace(scene.render, **view["render"]))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("view", type=Path)
    parser.add_argument("out", type=Path)
    parser.add_argument("--passes", type=int)
    args = parser.parse_args(argv)
    view = json.loads(args.view.read_text())
    prepared = prepare(scene_of_view(view))
    renderer = Renderer(prepared, GpuBackend(prepared))
    try:
        renderer.run(args.passes or view["passes"])
        np.save(args.out, renderer.image)
    finally:
        renderer.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
