"""Tonemapped 8-bit PNG previews: exposure (in stops), clamp, sRGB transfer."""

from __future__ import annotations

import os

import numpy as np
from PIL import Image

from beamviz.output.atomic import write_atomically


def tonemap(image: np.ndarray, exposure: float = 0.0) -> np.ndarray:
    """Linear (H, W, 3) radiance -> sRGB-encoded uint8, after scaling by 2**exposure."""
    x = np.clip(np.nan_to_num(image * 2.0 ** exposure, nan=0.0), 0.0, 1.0)
    srgb = np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)
    return np.round(srgb * 255.0).astype(np.uint8)


def write_png(path: str | os.PathLike, image: np.ndarray, exposure: float = 0.0) -> None:
    picture = Image.fromarray(tonemap(image, exposure), mode="RGB")
    write_atomically(path, lambda temp: picture.save(temp, format="PNG"))
