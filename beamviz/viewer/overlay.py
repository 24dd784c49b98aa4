"""The on-screen overlay: panels of text (stats, help) laid out in Python, drawn by one
instanced pass (shaders/passes/overlay.glsl) from the font atlas of viewer/font.py.

`compose()` is pure: it turns lines of text into instance records (a rectangle, a glyph index
or -1 for a solid panel, a colour), so what the overlay shows is testable without GL.

Panels fit the window, whatever its size (it is laid out again every frame, so a resize
too): a plain line wider than the panel can be is wrapped at spaces, a tabbed (help) line is
cut after its last whole glyph that fits, and the lines that do not fit below are dropped
from the bottom -- whole lines, never a glyph cut by the window's edge. So callers put the
most important lines first.
"""

from __future__ import annotations

import moderngl
import numpy as np

from beamviz.gpu.shaders import ShaderLibrary
from beamviz.viewer.font import COLUMNS, FontAtlas

#: One instance of the overlay pass; the attribute order matches overlay.glsl's locations.
OVERLAY_INSTANCE_DTYPE = np.dtype([
    ("rect", np.float32, 4),  # left, top, width, height; window pixels, y down
    ("glyph", np.float32),  # atlas cell, or -1 for a solid panel
    ("color", np.float32, 4),  # RGBA, straight alpha
])
OVERLAY_INSTANCE_FORMAT = "4f 1f 4f/i"
OVERLAY_INSTANCE_ATTRIBUTES = ("in_rect", "in_glyph", "in_color")

TEXT = (0.95, 0.95, 0.90, 1.0)
TITLE = (1.0, 0.82, 0.35, 1.0)
PANEL = (0.0, 0.0, 0.0, 0.62)
MARGIN = 6  # pixels between panels and the window edge
PADDING = 5  # pixels between a panel's edge and its text
TAB_GAP = 14  # pixels between the columns of a tabbed line


def _cut(text: str, atlas: FontAtlas, tabs: tuple[float, ...], max_width: float) -> str:
    """The longest start of `text` (at least one character) no wider than `max_width`."""
    end = len(text)
    while end > 1 and atlas.width(text[:end], tabs) > max_width:
        end -= 1
    return text[:end]


def _wrap(line: str, atlas: FontAtlas, tabs: tuple[float, ...], max_width: float) -> list[str]:
    """`line` as lines no wider than `max_width` (pixels at scale 1): see the module
    docstring."""
    if atlas.width(line, tabs) <= max_width:
        return [line]
    if "\t" in line:
        return [_cut(line, atlas, tabs, max_width)]
    out: list[str] = []
    current = ""
    for word in line.split(" "):
        trial = f"{current} {word}" if current else word
        if atlas.width(trial) <= max_width:
            current = trial
            continue
        if current:
            out.append(current)
        current = word
        while len(current) > 1 and atlas.width(current) > max_width:  # a word too long
            part = _cut(current, atlas, (), max_width)
            out.append(part)
            current = current[len(part):]
    if current:
        out.append(current)
    return out


def _panel(lines: list[str], atlas: FontAtlas, left: float, top: float, scale: int,
           room: tuple[float, float]) -> tuple[list[tuple], float, float]:
    """Instances for one panel of `lines` at (left, top) that fits in `room` (width,
    height, window pixels); returns (records, width, height), no records when not even one
    line fits."""
    inner_w = (room[0] - 2 * PADDING * scale) / scale
    rows = int((room[1] - 2 * PADDING * scale) // (atlas.line_height * scale))
    if inner_w < max(atlas.advances) or rows < 1:
        return [], 0.0, 0.0
    heads = [line.split("\t", 1)[0] for line in lines if "\t" in line]
    tabs = (max(atlas.width(h) for h in heads) + TAB_GAP,) if heads else ()
    fitted = [(row == 0, part) for row, line in enumerate(lines)
              for part in _wrap(line, atlas, tabs, inner_w)][:rows]
    lines = [part for _, part in fitted]
    width = max((atlas.width(line, tabs) for line in lines), default=0.0) * scale
    height = len(lines) * atlas.line_height * scale
    cell_w, cell_h = atlas.cell
    records = [((left, top, width + 2 * PADDING * scale, height + 2 * PADDING * scale), -1.0,
                PANEL)]
    for row, (title, line) in enumerate(fitted):
        y = top + (PADDING + row * atlas.line_height) * scale
        color = TITLE if title else TEXT
        for x, _, index in atlas.layout(line, 0.0, 0.0, tabs):
            records.append(((left + PADDING * scale + x * scale, y, cell_w * scale,
                             cell_h * scale), float(index), color))
    return records, width + 2 * PADDING * scale, height + 2 * PADDING * scale


def compose(stats: list[str], help_lines: list[str], atlas: FontAtlas,
            screen_size: tuple[int, int], scale: int = 1) -> np.ndarray:
    """Overlay instances: the stats panel at the top left, the help panel (if any) to its
    right when it fits, else below it; both inside the window (see the module docstring).
    Returns an OVERLAY_INSTANCE_DTYPE array."""
    width, height = screen_size
    records: list[tuple] = []
    part: list[tuple] = []
    stats_w = stats_h = 0.0
    if stats:
        part, stats_w, stats_h = _panel(stats, atlas, MARGIN, MARGIN, scale,
                                        (width - 2 * MARGIN, height - 2 * MARGIN))
        records += part
    if help_lines:
        unbounded = (float(2**31), float(2**31))
        _, help_w, _ = _panel(help_lines, atlas, 0.0, 0.0, scale, unbounded)
        if part and MARGIN + stats_w + MARGIN + help_w + MARGIN <= width:
            left, top = MARGIN + stats_w + MARGIN, MARGIN
        else:
            left, top = MARGIN, MARGIN + (stats_h + MARGIN if stats_h else 0.0)
        records += _panel(help_lines, atlas, left, top, scale,
                          (width - left - MARGIN, height - top - MARGIN))[0]
    out = np.zeros(len(records), OVERLAY_INSTANCE_DTYPE)
    for i, (rect, glyph, color) in enumerate(records):
        out[i] = (rect, glyph, color)
    return out


class OverlayPass:
    """Owns the overlay program, the atlas texture and a reusable instance buffer."""

    def __init__(self, ctx: moderngl.Context, shaders: ShaderLibrary, atlas: FontAtlas) -> None:
        self.ctx = ctx
        self.atlas = atlas
        self.program = shaders.program(ctx, "passes/overlay.glsl")
        height, width = atlas.pixels.shape
        self.texture = ctx.texture((width, height), 1, np.ascontiguousarray(atlas.pixels),
                                   dtype="f1")
        self.texture.filter = (moderngl.NEAREST, moderngl.NEAREST)
        self.capacity = 0
        self.buffer: moderngl.Buffer | None = None
        self.vao: moderngl.VertexArray | None = None

    def execute(self, screen: moderngl.Framebuffer, screen_size: tuple[int, int],
                instances: np.ndarray, scale: int = 1) -> None:
        """Blend `instances` (from `compose`) over what `screen` holds."""
        assert instances.dtype == OVERLAY_INSTANCE_DTYPE
        if len(instances) == 0:
            return
        if len(instances) > self.capacity:
            self.capacity = max(256, 2 * len(instances))
            if self.vao is not None:
                self.vao.release()
                self.buffer.release()
            self.buffer = self.ctx.buffer(reserve=self.capacity * OVERLAY_INSTANCE_DTYPE.itemsize)
            self.vao = self.ctx.vertex_array(self.program, [
                (self.buffer, OVERLAY_INSTANCE_FORMAT, *OVERLAY_INSTANCE_ATTRIBUTES)])
        self.buffer.write(instances.tobytes())
        p = self.program
        p["u_screen"].value = (float(screen_size[0]), float(screen_size[1]))
        p["u_cell"].value = (float(self.atlas.cell[0]), float(self.atlas.cell[1]))
        p["u_columns"].value = COLUMNS
        p["u_scale"].value = float(scale)
        p["u_atlas"].value = 0
        self.texture.use(0)
        screen.use()
        self.ctx.viewport = (0, 0, *screen_size)
        self.ctx.enable(moderngl.BLEND)
        self.ctx.blend_func = moderngl.SRC_ALPHA, moderngl.ONE_MINUS_SRC_ALPHA
        self.ctx.blend_equation = moderngl.FUNC_ADD
        self.vao.render(moderngl.TRIANGLE_STRIP, vertices=4, instances=len(instances))
        self.ctx.disable(moderngl.BLEND)

    def release(self) -> None:
        if self.vao is not None:
            self.vao.release()
            self.buffer.release()
        self.texture.release()
