"""Overlay layout: one panel per block of text, every glyph inside its panel and the window."""

from __future__ import annotations

import numpy as np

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
