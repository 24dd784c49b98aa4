"""Tonemapped 8-bit PNG previews: exposure (in stops), clamp, sRGB transfer; and 8-bit
pictures (a window's framebuffer), with the image's metadata as PNG text chunks."""

from __future__ import annotations

import os

import numpy as np
from PIL import Image
from PIL.PngImagePlugin import PngInfo

from beamviz.output.atomic import write_atomically


def tonemap(image: np.ndarray, exposure: float = 0.0) -> np.ndarray:
    """Linear (H, W, 3) radiance -> sRGB-encoded uint8, after scaling by 2**exposure."""
    x = np.clip(np.nan_to_num(image * 2.0 ** exposure, nan=0.0), 0.0, 1.0)
    srgb = np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)
    return np.round(srgb * 255.0).astype(np.uint8)


def write_png(path: str | os.PathLike, image: np.ndarray, exposure: float = 0.0, *,
              metadata: dict | None = None) -> None:
    """Write the tonemap of linear `image` (H, W, 3); `metadata` as in `write_rgb8_png`."""
    write_rgb8_png(path, tonemap(image, exposure), metadata=metadata)


def write_rgb8_png(path: str | os.PathLike, pixels: np.ndarray, *,
                   metadata: dict | None = None) -> None:
    """Write (H, W, 3) uint8 `pixels`, row 0 at the top; each `metadata` item becomes a
    text chunk (key, str(value)), as the EXR header holds them."""
    info = PngInfo()
    for key, value in (metadata or {}).items():
        info.add_text(str(key), str(value))
    picture = Image.fromarray(np.ascontiguousarray(pixels, np.uint8), mode="RGB")
    write_atomically(path, lambda temp: picture.save(temp, format="PNG", pnginfo=info))
