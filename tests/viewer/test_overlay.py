"""Overlay layout: one panel per block of text, every glyph inside its panel and the window."""

from __future__ import annotations

import numpy as np
import pytest

from beamviz.viewer.font import font_atlas
from beamviz.viewer.overlay import MARGIN, OVERLAY_INSTANCE_DTYPE, compose


def _panels(instances: np.ndarray) -> np.ndarray:
    return instances[instances["glyph"] < 0]


def test_stats_and_help_panels() -> None:
    atlas = font_atlas()
    stats = ["title", "pass GPU 3  CPU 4"]
    help_lines = ["keys", "S\tsave", "H, F1\thelp"]
    wide = compose(stats, help_lines, atlas, (1000, 600))
    assert wide.dtype == OVERLAY_INSTANCE_DTYPE
    panels = _panels(wide)
    assert len(panels) == 2
    (sl, st, sw, sh), (hl, ht, _, _) = panels["rect"]
    assert (sl, st) == (MARGIN, MARGIN)
    assert ht == MARGIN and hl > sl + sw  # help to the right when it fits
    glyphs = wide[wide["glyph"] >= 0]
    ink = sum(len(line.replace(" ", "").replace("\t", "")) for line in stats + help_lines)
    assert len(glyphs) == ink
    narrow = _panels(compose(stats, help_lines, atlas, (200, 600)))
    assert narrow["rect"][1][0] == MARGIN and narrow["rect"][1][1] > st + sh  # else below
    # Glyph cells start inside their panel (a glyph's cell includes its left margin).
    right_edge = panels["rect"][:, 0] + panels["rect"][:, 2]
    assert glyphs["rect"][:, 0].min() >= MARGIN
    assert glyphs["rect"][:, 0].max() < right_edge.max()


def test_tabbed_help_lines_align_their_second_column() -> None:
    atlas = font_atlas()
    out = compose([], ["help", "S\tsave", "left drag\torbit"], atlas, (800, 600))
    glyphs = out[out["glyph"] >= 0]
    # The first glyph after the tab on each tabbed line: "s" of save, "o" of orbit.
    s_index, o_index = ord("s") - 32, ord("o") - 32
    lefts_s = glyphs["rect"][glyphs["glyph"] == s_index][:, 0]
    lefts_o = glyphs["rect"][glyphs["glyph"] == o_index][:, 0]
    assert lefts_s.min() == lefts_o.min()


def test_nothing_to_show_is_empty() -> None:
    assert len(compose([], [], font_atlas(), (100, 100))) == 0


STATS = ["beamviz view spotlight_fog  film 64x48  zoom 8  [H: help]",
         "scene file not reloaded (showing the last good one): /tmp/some/folder/scene.toml: "
         "medium[0].sigma_s: must be >= 0, got -1",
         *[f"stats line {i}  with some words" for i in range(6)]]
HELP_LINES = ["keys (H or F1 hides this)", *[f"key {i}\twhat key {i} does" for i in range(14)]]


def _ink(lines: list[str]) -> int:
    return sum(len(line.replace(" ", "").replace("\t", "")) for line in lines)


@pytest.mark.parametrize("size", [(1280, 1024), (512, 384), (256, 120), (150, 300), (90, 40),
                                  (20, 20)])
def test_panels_fit_the_window_and_drop_whole_lines(size) -> None:
    atlas = font_atlas()
    out = compose(STATS, HELP_LINES, atlas, size)
    panels = _panels(out)
    glyphs = out[out["glyph"] >= 0]
    left, top, width, height = (panels["rect"][:, k] for k in range(4))
    # Every panel lies inside the window, its margins kept.
    assert np.all(left >= MARGIN) and np.all(top >= MARGIN)
    assert np.all(left + width <= size[0] - MARGIN)
    assert np.all(top + height <= size[1] - MARGIN)
    # Every glyph cell lies in a panel, whole rows only: text is never cut by an edge.
    for x, y, w, h in glyphs["rect"]:
        inside = ((left <= x) & (x < left + width) & (top <= y)
                  & (y + h <= top + height))
        assert inside.any(), (x, y, w, h)
    kept_lines = len(np.unique(glyphs["rect"][:, 1]))
    if size[1] >= 1000:
        assert len(glyphs) == _ink(STATS + HELP_LINES)  # room for all: nothing dropped
    assert kept_lines <= (size[1] - 2 * MARGIN) // atlas.line_height


def test_a_long_line_wraps_at_spaces_and_keeps_every_glyph() -> None:
    atlas = font_atlas()
    out = compose(STATS[:2], [], atlas, (300, 600))
    glyphs = out[out["glyph"] >= 0]
    assert len(glyphs) == _ink(STATS[:2])
    rows = len(np.unique(glyphs["rect"][:, 1]))
    assert rows > 2  # the title and the error went onto more lines than two
    # Lines are dropped from the bottom: a short window keeps the first ones.
    short = compose(STATS, [], atlas, (300, 2 * MARGIN + 10 + 2 * atlas.line_height))
    short_glyphs = short[short["glyph"] >= 0]
    assert len(np.unique(short_glyphs["rect"][:, 1])) == 2
    assert short_glyphs["color"][0].tolist() == pytest.approx([1.0, 0.82, 0.35, 1.0])
