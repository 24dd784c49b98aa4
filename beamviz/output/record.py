"""Reading back how an image was made, so that `beamviz render --from IMAGE` can make it
again: the EXR header that `metadata.image_metadata` writes, or the JSON a viewer save
writes beside its EXR. Both name the scene file, its SHA-256, the camera, the film, every
render setting, the backend, the estimator and the passes held.

The scene file must be unchanged (same SHA-256); when it is not, the error says which of
the recorded settings the file now gives differently, since an edit to the geometry, the
lights or the media cannot be named from a hash.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Any

from beamviz.errors import BeamvizInputError
from beamviz.output.metadata import camera_from_record, scene_sha256
from beamviz.scene import model as m
from beamviz.scene import schema
from beamviz.scene.load import render_settings

FLAG = "--from"
CAMERA_KEYS = ("position", "look_at", "up", "fov", "lens_radius", "focus_distance")


@dataclass(frozen=True)
class ImageRecord:
    """What an image records about how it was made."""

    path: Path
    scene_file: Path
    scene_sha256: str | None  # None: the record has none (an older viewer save)
    camera: m.Camera
    film: m.Film
    settings: m.RenderSettings
    passes: int
    backend: str
    estimator: str

    def scene(self) -> m.Scene:
        """The recorded scene: the scene file with the image's camera, film and settings.
        Raises BeamvizInputError when the file is gone or has changed."""
        from beamviz.scene.load import load_scene

        if not self.scene_file.is_file():
            self._fail(f"its scene file {self.scene_file} is not there")
        scene = load_scene(self.scene_file)
        if self.scene_sha256 is not None and scene_sha256(str(self.scene_file)) != \
                self.scene_sha256:
            changed = [f"{name} (image {ours!r}, file now {theirs!r})"
                       for name, ours, theirs in self._differences(scene)]
            self._fail(f"{self.scene_file} has changed since the image was made (SHA-256 "
                       "differs); " + ("recorded settings now different: " + "; ".join(changed)
                                       if changed else "the recorded settings are the same, "
                                       "so the geometry, lights or media changed"))
        return replace(scene, camera=self.camera, film=self.film, render=self.settings)

    def _differences(self, scene: m.Scene) -> list[tuple[str, Any, Any]]:
        """(key, recorded, in the file) for the recorded values the file gives otherwise;
        the pass count and the film are left out, since the command line often sets them."""
        out = []
        for f in fields(m.RenderSettings):
            ours, theirs = getattr(self.settings, f.name), getattr(scene.render, f.name)
            if f.name != "passes" and ours != theirs:
                out.append((f"render.{f.name}", ours, theirs))
        for key in CAMERA_KEYS:
            ours, theirs = getattr(self.camera, key), getattr(scene.camera, key)
            if ours != theirs:
                out.append((f"camera.{key}", ours, theirs))
        return out

    def _fail(self, problem: str) -> None:
        raise BeamvizInputError(f"{FLAG} {self.path}: {problem}")


def read_record(path: Path) -> ImageRecord:
    """The record of an EXR written by beamviz, or of a viewer save's JSON."""
    if not path.is_file():
        raise BeamvizInputError(f"{FLAG} {path}: file not found")
    if path.suffix.lower() == ".json":
        return _from_view(path)
    if path.suffix.lower() == ".exr":
        return _from_exr(path)
    raise BeamvizInputError(f"{FLAG} {path}: expected a beamviz EXR or a viewer's .json")


def _from_exr(path: Path) -> ImageRecord:
    from beamviz.output.exr import read_exr

    try:
        meta = read_exr(path)[1]
    except Exception as err:  # OpenEXR raises its own errors for a damaged file
        raise BeamvizInputError(f"{FLAG} {path}: not a readable EXR ({err})") from None
    missing = [k for k in ("scene", "scene_sha256", "camera", "film", "passes", "backend")
               if k not in meta]
    if missing:
        raise BeamvizInputError(f"{FLAG} {path}: the header lacks {', '.join(missing)} (not "
                                "written by this version of beamviz)")
    width, _, height = meta["film"].partition("x")
    passes = _parse_int(path, "passes", meta["passes"])
    settings = {"passes": passes}
    for key in schema.RENDER.keys:
        if key.name == "passes":
            continue
        if key.name not in meta:
            raise BeamvizInputError(f"{FLAG} {path}: the header lacks the setting {key.name}")
        if meta[key.name] != "None":  # an optional setting left unset
            settings[key.name] = _parse_setting(path, key, meta[key.name])
    sha = meta["scene_sha256"]
    return ImageRecord(
        path=path, scene_file=Path(meta["scene"]),
        scene_sha256=None if sha == "none" else sha,
        camera=_camera(path, json.loads(meta["camera"])),
        film=m.Film(_parse_int(path, "film", width), _parse_int(path, "film", height)),
        settings=render_settings(settings, source=f"{FLAG} {path}"), passes=passes,
        backend=meta["backend"], estimator=meta.get("estimator", "bb1d"))


def _from_view(path: Path) -> ImageRecord:
    try:
        view = json.loads(path.read_text(encoding="utf-8"))
        passes = int(view["passes"])
        settings = render_settings({**view["render"], "passes": passes},
                                   source=f"{FLAG} {path}")
        return ImageRecord(
            path=path, scene_file=Path(view["scene"]),
            scene_sha256=view.get("scene_sha256"), camera=_camera(path, view["camera"]),
            film=m.Film(int(view["film"]["width"]), int(view["film"]["height"])),
            settings=settings, passes=passes, backend="gpu",
            estimator=view.get("estimator", "bb1d"))
    except (ValueError, KeyError, TypeError) as err:
        raise BeamvizInputError(f"{FLAG} {path}: not a viewer save ({type(err).__name__}: "
                                f"{err})") from None


def _camera(path: Path, cam: dict[str, Any]) -> m.Camera:
    try:
        return camera_from_record(cam)
    except (KeyError, TypeError, ValueError) as err:
        raise BeamvizInputError(f"{FLAG} {path}: camera record unreadable ({err})") from None


def _parse_int(path: Path, key: str, text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise BeamvizInputError(f"{FLAG} {path}: header {key} = {text!r} is not an "
                                "integer") from None


def _parse_setting(path: Path, key: schema.Key, text: str) -> Any:
    """A render setting from its header string, read as its kind in the scene format
    (`metadata.image_metadata` writes booleans as yes/no and numbers by repr, so floats come
    back exactly); `render_settings` then checks it as the loader does."""
    if key.kind == schema.BOOLEAN:
        return text == "yes"
    if key.kind == schema.INTEGER:
        return _parse_int(path, key.name, text)
    if key.kind == schema.NUMBER:
        try:
            return float(text)
        except ValueError:
            raise BeamvizInputError(f"{FLAG} {path}: header {key.name} = {text!r} is not a "
                                    "number") from None
    return text
