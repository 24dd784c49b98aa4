"""The glyph atlas covers printable ASCII with distinct, inked glyphs and proportional layout."""

from __future__ import annotations

import itertools

import numpy as np

from beamviz.viewer.font import COLUMNS, FIRST_CODE, LAST_CODE, PAD, font_atlas


def test_atlas_shape_and_glyphs() -> None:
    atlas = font_atlas()
    cell_w, cell_h = atlas.cell
    rows = -(-(LAST_CODE - FIRST_CODE + 1) // COLUMNS)
    assert atlas.pixels.shape == (rows * cell_h, COLUMNS * cell_w)
    assert atlas.pixels.dtype == np.uint8
    assert not atlas.glyph(" ").any()
    printable = [chr(c) for c in range(33, 127)]
    for ch in printable:
        assert (atlas.glyph(ch) > 64).sum() >= 2, f"glyph {ch!r} has no ink"
    shapes = {atlas.glyph(ch).tobytes() for ch in printable}
    assert len(shapes) >= len(printable) - 2  # e.g. l/I may coincide in a small font
    assert np.array_equal(atlas.glyph("\u00e9"), atlas.glyph("\x7f"))  # outside ASCII: a box


def test_layout_advances_and_tabs() -> None:
    atlas = font_atlas()
    cells = atlas.layout("Hi there", 10.0, 20.0)
    assert len(cells) == 7  # the space draws nothing
    assert cells[0] == (10.0 - PAD, 20.0, ord("H") - FIRST_CODE)
    assert all(b[0] > a[0] for a, b in itertools.pairwise(cells))
    assert atlas.width("Hi") == atlas.advances[ord("H") - 32] + atlas.advances[ord("i") - 32]
    tabbed = atlas.layout("a\tb", 0.0, 0.0, (100.0,))
    assert tabbed[1][0] == 100.0 - PAD
    assert atlas.width("a\tb", (100.0,)) == 100.0 + atlas.advances[ord("b") - 32]
    assert atlas.line_height >= 10


def test_printable_spells_the_loaders_symbols_in_ascii() -> None:
    from beamviz.viewer.font import printable

    assert printable("g must be ≥ 0 and < 1, σ_s × 2") == "g must be >= 0 and < 1, sigma_s x 2"
    assert printable("naïve") == "na?ve"
