"""Progressive state saved to disk and restored, so a long render survives being stopped.

A checkpoint holds the float64 running sum, the number of passes it holds, the radius of the
last pass and a hash of everything that determines the passes (the scene with its settings,
mesh file contents, the backend). Each pass draws from its own random stream (seed, pass
index), so the pass index is the whole RNG position and a resumed render equals an
uninterrupted one. A render spread over workers can also have finished ranges of passes
beyond the first missing one; the checkpoint keeps their sums apart ("ahead"), so that a
resume on workers renders only the gap, and a resume in one process (which reads the sum of
passes 1..k alone) renders them again. Files are written atomically and read without pickle.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from beamviz.errors import BeamvizInputError
from beamviz.output.atomic import write_atomically
from beamviz.scene import model as m

FORMAT_VERSION = 1


def scene_hash(scene: m.Scene, backend: str) -> str:
    """SHA-256 of what decides the pass images: every authored value except the pass count
    and file locations, mesh file contents, and the backend."""
    data = dataclasses.asdict(scene)
    data.pop("source")
    data.pop("base_dir")
    data["render"].pop("passes")
    digest = hashlib.sha256(json.dumps(data, sort_keys=True, default=str).encode())
    for shape in scene.shapes:
        if isinstance(shape.geometry, m.MeshShape):
            digest.update((Path(scene.base_dir) / shape.geometry.file).read_bytes())
    digest.update(backend.encode())
    return digest.hexdigest()


@dataclass(frozen=True)
class AheadRange:
    """Passes first..last, finished while an earlier pass was not."""

    first: int
    last: int
    total: np.ndarray  # (H, W, 3) float64 sum of their pass images
    radius: float  # the beam radius of pass `last`


@dataclass(frozen=True)
class Checkpoint:
    total: np.ndarray  # (H, W, 3) float64 sum of the pass images 1..passes
    passes: int
    radius: float
    scene_hash: str
    ahead: tuple[AheadRange, ...] = ()  # sorted, disjoint, all beyond pass `passes` + 1

    def save(self, path: str | os.PathLike) -> None:
        def write(temp: str) -> None:
            shape = (0, *self.total.shape)
            with open(temp, "wb") as f:
                np.savez(f, total=self.total, passes=self.passes, radius=self.radius,
                         scene_hash=self.scene_hash, version=FORMAT_VERSION,
                         ahead_spans=np.array([(r.first, r.last) for r in self.ahead],
                                              np.int64).reshape(-1, 2),
                         ahead_totals=np.array([r.total for r in self.ahead],
                                               np.float64).reshape(-1, *shape[1:]),
                         ahead_radii=np.array([r.radius for r in self.ahead], np.float64))

        write_atomically(path, write)

    @staticmethod
    def load(path: str | os.PathLike) -> Checkpoint:
        try:
            z = np.load(path, allow_pickle=False)
        except FileNotFoundError:
            raise BeamvizInputError(f"{path}: checkpoint file not found") from None
        except (OSError, ValueError, EOFError, zipfile.BadZipFile) as err:
            raise BeamvizInputError(f"{path}: not a beamviz checkpoint ({err})") from None
        if not isinstance(z, np.lib.npyio.NpzFile):
            raise BeamvizInputError(f"{path}: not a beamviz checkpoint (a bare array)")
        with z:
            try:
                fields = {k: z[k] for k in ("version", "total", "passes", "radius",
                                            "scene_hash")}
                # Absent from the checkpoints of one process written before workers existed.
                spans, totals, radii = (z[k] if k in z.files else None for k in
                                        ("ahead_spans", "ahead_totals", "ahead_radii"))
            except (KeyError, ValueError, OSError, EOFError, zipfile.BadZipFile) as err:
                raise BeamvizInputError(f"{path}: damaged checkpoint ({err})") from None
        scalars = ("version", "passes", "radius", "scene_hash")
        if any(fields[k].shape != () for k in scalars) or fields["total"].ndim != 3:
            raise BeamvizInputError(f"{path}: damaged checkpoint (fields of the wrong shape)")
        try:
            version = int(fields["version"])
            ahead = () if spans is None else tuple(
                AheadRange(int(a), int(b), np.array(t, np.float64), float(r))
                for (a, b), t, r in zip(spans, totals, radii, strict=True))
            checkpoint = Checkpoint(np.array(fields["total"], np.float64),
                                    int(fields["passes"]), float(fields["radius"]),
                                    str(fields["scene_hash"]), ahead)
        except (TypeError, ValueError) as err:
            raise BeamvizInputError(f"{path}: damaged checkpoint ({err})") from None
        if version != FORMAT_VERSION:
            raise BeamvizInputError(f"{path}: checkpoint format {version}, this beamviz reads "
                                    f"{FORMAT_VERSION}")
        return checkpoint

    def check_matches(self, path: str | os.PathLike, expected_hash: str,
                      shape: tuple[int, ...]) -> None:
        if self.scene_hash != expected_hash:
            raise BeamvizInputError(
                f"{path}: checkpoint is from another scene or other settings (seed, beams per "
                "pass, radius, size, backend...); resume with the same ones")
        if self.total.shape != shape or not np.all(np.isfinite(self.total)):
            raise BeamvizInputError(f"{path}: checkpoint image is damaged or of another size")
        if not 1 <= self.passes <= 2**40 or not (np.isfinite(self.radius) and self.radius > 0):
            raise BeamvizInputError(f"{path}: damaged checkpoint (passes {self.passes}, "
                                    f"radius {self.radius})")
        lowest = self.passes + 2  # beyond the first missing pass
        for r in self.ahead:
            if not (lowest <= r.first <= r.last <= 2**40 and r.total.shape == shape
                    and np.all(np.isfinite(r.total)) and np.isfinite(r.radius)
                    and r.radius > 0):
                raise BeamvizInputError(f"{path}: damaged checkpoint (passes {r.first}-"
                                        f"{r.last} kept ahead)")
            lowest = r.last + 1
