"""Linear float32 RGB OpenEXR files with render metadata in the header."""

from __future__ import annotations

import os

import numpy as np
import OpenEXR

from beamviz.output.atomic import write_atomically

# The pixels are linear RGB (docs/scene-format.md) with the sRGB / Rec. 709 primaries and a
# D65 white: red, green, blue and white as CIE xy, in the standard attribute that says so.
REC709_CHROMATICITIES = (0.64, 0.33, 0.30, 0.60, 0.15, 0.06, 0.3127, 0.3290)


def write_exr(path: str | os.PathLike, image: np.ndarray,
              metadata: dict[str, str | int | float] | None = None) -> None:
    """Write (H, W, 3) linear radiance as float32 RGB; row 0 is the top of the picture.

    metadata : extra header attributes (e.g. scene, seed, passes), stored as strings.
    """
    pixels = np.ascontiguousarray(image, dtype=np.float32)
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage,
              "chromaticities": REC709_CHROMATICITIES}
    for key, value in (metadata or {}).items():
        header[f"beamviz:{key}"] = str(value)
    channels = {"RGB": pixels}
    write_atomically(path, lambda temp: OpenEXR.File(header, channels).write(temp))


def read_exr(path: str | os.PathLike) -> tuple[np.ndarray, dict[str, str]]:
    """Read an EXR written by `write_exr`: (H, W, 3) float32 pixels and beamviz metadata."""
    with OpenEXR.File(str(path)) as f:
        pixels = np.array(f.channels()["RGB"].pixels, dtype=np.float32)
        meta = {k.removeprefix("beamviz:"): str(v) for k, v in f.header().items()
                if k.startswith("beamviz:")}
    return pixels, meta
