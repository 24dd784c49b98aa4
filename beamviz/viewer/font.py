"""The overlay's font: a glyph atlas for printable ASCII, rasterised once at start-up.

The glyphs come from the font Pillow embeds in its own source: `ImageFont.load_default(size)`
(Aileron Regular, antialiased by FreeType, Pillow >= 10.1), or, where Pillow lacks FreeType,
its fixed 6×11 bitmap font (`load_default_imagefont`). Each glyph is drawn into one cell of a
16 × 6 grid for codes 32-127, with its advance width kept for proportional layout. Pillow is
already a dependency (PNG output), so the viewer needs no font file and no GUI toolkit;
docs/viewer.md says why this beat imgui-bundle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cache

import numpy as np
from PIL import Image, ImageDraw, ImageFont

FIRST_CODE, LAST_CODE = 32, 127  # 127 (DEL) is drawn as a box: the "unknown character"
COLUMNS = 16
DEFAULT_SIZE = 13  # pixels; about 16-pixel lines
PAD = 2  # pixels of cell margin each side, for glyphs that overhang their advance


@dataclass(frozen=True)
class FontAtlas:
    """Glyph coverage for codes FIRST_CODE..LAST_CODE.

    pixels : (rows * cell_h, COLUMNS * cell_w) uint8 coverage, 255 = ink; row 0 is the top.
    cell : (cell_w, cell_h) pixel size of one cell; a glyph's pen origin sits PAD pixels in
        from the cell's left edge, its ascender line at the cell's top.
    advances : (LAST_CODE - FIRST_CODE + 1,) float64 advance widths, pixels.
    line_height : pixels from one baseline to the next.
    """

    pixels: np.ndarray
    cell: tuple[int, int]
    advances: np.ndarray
    line_height: int

    def glyph_index(self, char: str) -> int:
        """Atlas cell of `char`; anything outside printable ASCII maps to the box glyph."""
        code = ord(char)
        if not FIRST_CODE <= code < LAST_CODE:
            code = LAST_CODE
        return code - FIRST_CODE

    def glyph(self, char: str) -> np.ndarray:
        """(cell_h, cell_w) uint8 coverage of one character's cell."""
        w, h = self.cell
        row, col = divmod(self.glyph_index(char), COLUMNS)
        return self.pixels[row * h:(row + 1) * h, col * w:(col + 1) * w]

    def layout(self, text: str, x: float, y: float,
               tab_stops: tuple[float, ...] = ()) -> list[tuple[float, float, int]]:
        """Cells to draw for one line: (left, top, glyph index) in pixels, y down.

        Spaces produce no cell. A tab moves the pen to the next of `tab_stops` (offsets from
        `x`) that lies right of it.
        """
        cells = []
        pen = 0.0
        for char in text:
            if char == "\t":
                pen = next((s for s in tab_stops if s > pen), pen + self.advances[0])
                continue
            index = self.glyph_index(char)
            if char != " ":
                cells.append((float(round(x + pen)) - PAD, float(y), index))
            pen += float(self.advances[index])
        return cells

    def width(self, text: str, tab_stops: tuple[float, ...] = ()) -> float:
        """Advance width of `text` in pixels (tabs as in `layout`)."""
        pen = 0.0
        for char in text:
            if char == "\t":
                pen = next((s for s in tab_stops if s > pen), pen + self.advances[0])
            else:
                pen += float(self.advances[self.glyph_index(char)])
        return pen


#: Letters the atlas lacks that the loader's messages use.
_ASCII = str.maketrans({"≥": ">=", "≤": "<=", "×": "x", "·": "*", "²": "^2", "³": "^3",
                        "σ": "sigma", "α": "alpha", "→": "->", "–": "-", "—": "-"})


def printable(text: str) -> str:
    """`text` in the printable ASCII the atlas covers (what it cannot spell becomes '?')."""
    return text.translate(_ASCII).encode("ascii", "replace").decode("ascii")


def _load_font(size: int) -> ImageFont.ImageFont | ImageFont.FreeTypeFont:
    try:
        return ImageFont.load_default(size=size)  # FreeType build of Pillow >= 10.1
    except (TypeError, ImportError, OSError):
        return ImageFont.load_default_imagefont()


@cache
def font_atlas(size: int = DEFAULT_SIZE) -> FontAtlas:
    """The atlas for a `size`-pixel font (cached: one per size per process)."""
    font = _load_font(size)
    codes = range(FIRST_CODE, LAST_CODE)
    advances = [float(font.getlength(chr(c))) for c in codes]
    box_advance = advances[ord("M") - FIRST_CODE]
    advances.append(box_advance)
    if isinstance(font, ImageFont.FreeTypeFont):
        ascent, descent = font.getmetrics()
        line_height = ascent + descent + 1
    else:
        line_height = int(font.getbbox("Mg")[3]) + 1
    cell_w = math.ceil(max(advances)) + 2 * PAD
    cell_h = line_height
    rows = -(-len(advances) // COLUMNS)
    sheet = Image.new("L", (COLUMNS * cell_w, rows * cell_h), 0)
    draw = ImageDraw.Draw(sheet)
    for i, code in enumerate(codes):
        row, col = divmod(i, COLUMNS)
        draw.text((col * cell_w + PAD, row * cell_h), chr(code), font=font, fill=255)
    row, col = divmod(len(advances) - 1, COLUMNS)
    left, top = col * cell_w + PAD, row * cell_h
    draw.rectangle((left + 1, top + 2, left + math.ceil(box_advance) - 2, top + cell_h - 4),
                   outline=255)
    return FontAtlas(np.asarray(sheet, np.uint8).copy(), (cell_w, cell_h),
                     np.asarray(advances, np.float64), line_height)
