"""glfw input becomes the controller's neutral events (no window needed)."""

from __future__ import annotations

from collections import deque

import glfw
import pytest

from beamviz.viewer.window import Window, key_name, mod_names


def test_key_names() -> None:
    assert key_name(glfw.KEY_S) == "S"
    assert key_name(glfw.KEY_E) == "E"
    assert key_name(glfw.KEY_F1) == "F1"
    assert key_name(glfw.KEY_PAGE_DOWN) == "PAGE_DOWN"
    assert key_name(glfw.KEY_ESCAPE) == "ESCAPE"
    assert key_name(glfw.KEY_7) == "7"
    assert key_name(glfw.KEY_TAB) is None


def test_modifiers() -> None:
    assert mod_names(glfw.MOD_SHIFT | glfw.MOD_CONTROL) == {"shift", "ctrl"}
    assert mod_names(0) == frozenset()


def _bare_window(monkeypatch: pytest.MonkeyPatch) -> Window:
    """A Window without a real glfw window: enough to drive its input callbacks."""
    window = Window.__new__(Window)
    window.handle = None
    window.events = deque()
    window._button = None
    window._button_mods = frozenset()
    window._cursor = None
    monkeypatch.setattr(glfw, "get_cursor_pos", lambda handle: (10.0, 10.0))
    return window


def test_input_callbacks_make_neutral_events(monkeypatch: pytest.MonkeyPatch) -> None:
    w = _bare_window(monkeypatch)
    w._on_key(None, glfw.KEY_E, 0, glfw.PRESS, glfw.MOD_SHIFT)
    w._on_key(None, glfw.KEY_E, 0, glfw.REPEAT, 0)
    w._on_key(None, glfw.KEY_E, 0, glfw.RELEASE, 0)
    w._on_key(None, glfw.KEY_TAB, 0, glfw.PRESS, 0)  # unbound: nothing
    w._on_cursor(None, 50.0, 50.0)  # no button held: no drag
    w._on_button(None, glfw.MOUSE_BUTTON_LEFT, glfw.PRESS, glfw.MOD_CONTROL)
    w._on_cursor(None, 15.0, 7.0)
    w._on_cursor(None, 15.0, 7.0)  # no movement: nothing
    w._on_button(None, glfw.MOUSE_BUTTON_RIGHT, glfw.PRESS, 0)  # a second button is ignored
    w._on_cursor(None, 16.0, 9.0)
    w._on_button(None, glfw.MOUSE_BUTTON_LEFT, glfw.RELEASE, 0)
    w._on_cursor(None, 30.0, 30.0)
    w._on_scroll(None, 0.0, -1.0)
    w._on_framebuffer(None, 300, 200)
    assert w._drain() == [
        ("key", "E", frozenset({"shift"})),
        ("key", "E", frozenset()),
        ("drag", 5.0, -3.0, "left", frozenset({"ctrl"})),
        ("drag", 1.0, 2.0, "left", frozenset({"ctrl"})),
        ("scroll", -1.0),
        ("resize", 300, 200),
    ]
    assert w._drain() == []
