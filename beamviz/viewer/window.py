"""The viewer's window: glfw input turned into plain events, plus swap, resize and close.

The window and its GL context come from `beamviz.gpu.context.create_window` (the only place
contexts are made, STYLE.md rule 1). The event loop still needs glfw itself -- polling,
input callbacks, swapping -- and this is the one module outside gpu/context.py that imports
it, so the rest of the viewer sees only neutral events:

    ("key", name, mods)                    name: "A".."Z", "0".."9", "F1".."F12", "UP", "DOWN",
                                           "LEFT", "RIGHT", "PAGE_UP", "PAGE_DOWN", "ESCAPE"
    ("drag", dx, dy, button, mods)         window pixels, y down; button "left"/"right"/"middle"
    ("scroll", offset)                     wheel steps, positive away from the user
    ("resize", width, height)              new framebuffer size, pixels
"""

from __future__ import annotations

from collections import deque
from typing import Any

import glfw

from beamviz.gpu.context import create_window, destroy_window

_NAMED_KEYS = {
    glfw.KEY_UP: "UP", glfw.KEY_DOWN: "DOWN", glfw.KEY_LEFT: "LEFT", glfw.KEY_RIGHT: "RIGHT",
    glfw.KEY_PAGE_UP: "PAGE_UP", glfw.KEY_PAGE_DOWN: "PAGE_DOWN", glfw.KEY_ESCAPE: "ESCAPE",
}
_BUTTONS = {glfw.MOUSE_BUTTON_LEFT: "left", glfw.MOUSE_BUTTON_RIGHT: "right",
            glfw.MOUSE_BUTTON_MIDDLE: "middle"}


def key_name(key: int) -> str | None:
    """The viewer's name for a glfw key code (None for keys the viewer ignores)."""
    if glfw.KEY_A <= key <= glfw.KEY_Z:
        return chr(ord("A") + key - glfw.KEY_A)
    if glfw.KEY_0 <= key <= glfw.KEY_9:
        return chr(ord("0") + key - glfw.KEY_0)
    if glfw.KEY_F1 <= key <= glfw.KEY_F12:
        return f"F{key - glfw.KEY_F1 + 1}"
    return _NAMED_KEYS.get(key)


def mod_names(mods: int) -> frozenset[str]:
    names = set()
    if mods & glfw.MOD_SHIFT:
        names.add("shift")
    if mods & glfw.MOD_CONTROL:
        names.add("ctrl")
    if mods & glfw.MOD_ALT:
        names.add("alt")
    return frozenset(names)


class Window:
    """A glfw window with a moderngl context; collects input as neutral events."""

    def __init__(self, width: int, height: int, title: str, *, visible: bool = True) -> None:
        self.handle, self.ctx = create_window(width, height, title, visible=visible)
        glfw.swap_interval(0)  # the loop paces itself; a vsync wait would delay every pass
        self.events: deque[tuple[Any, ...]] = deque()
        self._button: str | None = None
        self._button_mods: frozenset[str] = frozenset()
        self._cursor: tuple[float, float] | None = None
        glfw.set_key_callback(self.handle, self._on_key)
        glfw.set_mouse_button_callback(self.handle, self._on_button)
        glfw.set_cursor_pos_callback(self.handle, self._on_cursor)
        glfw.set_scroll_callback(self.handle, self._on_scroll)
        glfw.set_framebuffer_size_callback(self.handle, self._on_framebuffer)

    # -- glfw callbacks (run inside poll/wait, on the main thread) ------------------------

    def _on_key(self, _window, key: int, _scancode: int, action: int, mods: int) -> None:
        if action in (glfw.PRESS, glfw.REPEAT):
            name = key_name(key)
            if name is not None:
                self.events.append(("key", name, mod_names(mods)))

    def _on_button(self, _window, button: int, action: int, mods: int) -> None:
        name = _BUTTONS.get(button)
        if name is None:
            return
        if action == glfw.PRESS and self._button is None:
            self._button, self._button_mods = name, mod_names(mods)
            self._cursor = glfw.get_cursor_pos(self.handle)
        elif action == glfw.RELEASE and name == self._button:
            self._button = None

    def _on_cursor(self, _window, x: float, y: float) -> None:
        if self._button is not None and self._cursor is not None:
            dx, dy = x - self._cursor[0], y - self._cursor[1]
            if dx or dy:
                self.events.append(("drag", dx, dy, self._button, self._button_mods))
        self._cursor = (x, y)

    def _on_scroll(self, _window, _x: float, y: float) -> None:
        if y:
            self.events.append(("scroll", y))

    def _on_framebuffer(self, _window, width: int, height: int) -> None:
        self.events.append(("resize", width, height))

    # -- the loop's calls ------------------------------------------------------------------

    def poll(self) -> list[tuple[Any, ...]]:
        """Process pending window events; return the input gathered since the last call."""
        glfw.poll_events()
        return self._drain()

    def wait(self, timeout: float) -> list[tuple[Any, ...]]:
        """Sleep until input, `wake()` or `timeout` seconds; return the input gathered."""
        glfw.wait_events_timeout(timeout)
        return self._drain()

    def _drain(self) -> list[tuple[Any, ...]]:
        events = list(self.events)
        self.events.clear()
        return events

    def wake(self) -> None:
        """End a `wait()` early; safe to call from any thread (the shooter worker does)."""
        glfw.post_empty_event()

    @property
    def framebuffer_size(self) -> tuple[int, int]:
        width, height = glfw.get_framebuffer_size(self.handle)
        return int(width), int(height)

    def set_size(self, width: int, height: int) -> None:
        glfw.set_window_size(self.handle, int(width), int(height))

    @property
    def should_close(self) -> bool:
        return bool(glfw.window_should_close(self.handle))

    def request_close(self) -> None:
        """As if the user clicked the close box."""
        glfw.set_window_should_close(self.handle, True)

    def swap(self) -> None:
        glfw.swap_buffers(self.handle)

    def close(self) -> None:
        destroy_window(self.handle)
