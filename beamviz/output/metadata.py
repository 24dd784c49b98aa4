"""What an output image says about how it was made, built in one place for every writer (the
render command and the viewer's save): the scene file and its SHA-256, the beamviz version,
every render setting that decides the image, the camera and film, the backend and
estimator, the passes held and whether the render finished."""

from __future__ import annotations

import hashlib
import json
from dataclasses import fields
from pathlib import Path
from typing import Any

from beamviz import __version__
from beamviz.scene import model as m
from beamviz.scene.prepare import PreparedScene


def scene_sha256(source: str) -> str:
    """SHA-256 of the scene file's bytes, or "none" for a scene that came from no file."""
    path = Path(source)
    return hashlib.sha256(path.read_bytes()).hexdigest() if path.is_file() else "none"


def camera_record(camera: m.Camera) -> dict[str, Any]:
    """The camera as JSON types, as the EXR header and the viewer's saved views record it."""
    return {"position": list(camera.position), "look_at": list(camera.look_at),
            "up": list(camera.up), "fov": camera.fov, "lens_radius": camera.lens_radius,
            "focus_distance": camera.focus_distance}


def camera_from_record(record: dict[str, Any]) -> m.Camera:
    """The camera `camera_record` wrote (a record without the lens keys is a pinhole).
    Raises KeyError, TypeError or ValueError on a malformed record."""
    return m.Camera(position=tuple(record["position"]), look_at=tuple(record["look_at"]),
                    up=tuple(record["up"]), fov=float(record["fov"]),
                    lens_radius=float(record.get("lens_radius", 0.0)),
                    focus_distance=record.get("focus_distance"))


def image_metadata(prepared: PreparedScene, *, passes: int, backend: str, estimator: str,
                   complete: bool = True) -> dict[str, str | int | float]:
    """The header attributes of an image of `prepared` holding `passes` passes."""
    scene, settings = prepared.scene, prepared.settings
    source = Path(scene.source)
    meta: dict[str, str | int | float] = {
        # An absolute path, so that `render --from` finds the file from any folder.
        "scene": str(source.resolve()) if source.is_file() else scene.source,
        "scene_sha256": scene_sha256(scene.source),
        "version": __version__, "passes": passes, "backend": backend, "estimator": estimator,
        "complete": "yes" if complete else "no",
        "film": f"{scene.film.width}x{scene.film.height}",
        "camera": json.dumps(camera_record(scene.camera)),
        # The surface photons' pass-1 radius as used (the authored one, or the derived one).
        "surface_radius": prepared.surface_radius,
    }
    # The adaptive widths' clamp as used (the authored bounds, or the derived ones).
    meta["beam_width_min"], meta["beam_width_max"] = m.adaptive_width_range(settings)
    for field in fields(settings):
        if field.name not in ("passes", "surface_radius", "beam_width_min", "beam_width_max"):
            value = getattr(settings, field.name)
            meta[field.name] = ("yes" if value else "no") if isinstance(value, bool) else value
    return meta
