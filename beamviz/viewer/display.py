"""The display pass: the running average, tonemapped (exposure, gamma, sRGB) into the window.

This and the overlay are the only GL drawing the viewer adds; the passes themselves are
`GpuBackend`'s. The average is uploaded once per accumulated pass, not per frame.
"""

from __future__ import annotations

import moderngl
import numpy as np

from beamviz.gpu.shaders import ShaderLibrary
from beamviz.gpu.targets import to_gl_rows
from beamviz.viewer.controller import DEFAULT_GAMMA


def fit_rect(image_size: tuple[int, int],
             screen_size: tuple[int, int]) -> tuple[int, int, int, int]:
    """GL viewport (x, y, w, h) that shows `image_size` centred in `screen_size`, aspect kept.

    Magnification is rounded down to a whole number when it is at least 1, so film pixels stay
    square blocks of equal size (the viewer's zoom).
    """
    iw, ih = image_size
    sw, sh = screen_size
    scale = min(sw / iw, sh / ih)
    if scale >= 1.0:
        scale = float(int(scale))
    w, h = max(1, round(iw * scale)), max(1, round(ih * scale))
    return ((sw - w) // 2, (sh - h) // 2, w, h)


class DisplayPass:
    """Owns the display program and the texture holding the displayed average."""

    def __init__(self, ctx: moderngl.Context, shaders: ShaderLibrary) -> None:
        self.ctx = ctx
        self.program = shaders.program(ctx, "passes/display.glsl", {"GAMMA_REF": DEFAULT_GAMMA})
        self.vao = ctx.vertex_array(self.program, [])
        self.texture: moderngl.Texture | None = None

    @property
    def image_size(self) -> tuple[int, int] | None:
        return None if self.texture is None else self.texture.size

    def upload(self, image: np.ndarray) -> None:
        """Show `image`: (H, W, 3) linear radiance, row 0 at the top (float64 is narrowed)."""
        height, width, _ = image.shape
        if self.texture is None or self.texture.size != (width, height):
            if self.texture is not None:
                self.texture.release()
            self.texture = self.ctx.texture((width, height), 3, dtype="f4")
            self.texture.filter = (moderngl.NEAREST, moderngl.NEAREST)
            self.texture.repeat_x = self.texture.repeat_y = False
        self.texture.write(to_gl_rows(image.astype(np.float32)).tobytes())

    def execute(self, screen: moderngl.Framebuffer, screen_size: tuple[int, int],
                exposure: float, gamma: float) -> None:
        """Clear `screen` and draw the image fitted into it (nothing yet: just the clear)."""
        screen.use()
        self.ctx.viewport = (0, 0, *screen_size)
        self.ctx.disable(moderngl.BLEND | moderngl.DEPTH_TEST | moderngl.CULL_FACE)
        screen.clear(0.08, 0.08, 0.09, 1.0, viewport=(0, 0, *screen_size))
        if self.texture is None:
            return
        self.ctx.viewport = fit_rect(self.texture.size, screen_size)
        self.program["u_image"].value = 0
        self.program["u_exposure"].value = float(exposure)
        self.program["u_gamma"].value = float(gamma)
        self.texture.use(0)
        self.vao.render(moderngl.TRIANGLES, vertices=3)
        self.ctx.viewport = (0, 0, *screen_size)

    def release(self) -> None:
        self.vao.release()
        if self.texture is not None:
            self.texture.release()
