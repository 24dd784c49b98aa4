"""Scripted input for the viewer (`--script FILE`): timed key and mouse events, one JSON
object per line, replayed through the same controller calls as real input.

Each event waits until the current progression has accumulated at least ``after_pass``
passes (0 or absent: at once), in file order; an event that restarts the progression (a
camera move, α, beams per pass, a resize) makes the following ``after_pass`` values count
passes of the new progression. Blank lines and lines starting with ``#`` are skipped.

One action per event::

    {"after_pass": 3, "key": "S"}                       a key press; "shift+E", "ctrl+F1"...
    {"after_pass": 2, "mouse_drag": [dx, dy], "button": "left", "mods": ["shift"]}
    {"after_pass": 1, "scroll": 2.0}                    mouse wheel (positive: away, closer)
    {"after_pass": 2, "resize": [640, 480]}             window framebuffer size, pixels
    {"after_pass": 3, "screenshot": "shot.png"}         the window framebuffer, overlay and all
    {"after_pass": 3, "dump": "state.json"}             the controller state and overlay text
    {"after_pass": 2, "write_scene": "edit.toml"}       save edit.toml's text as the scene
                                                        file, as an editor would (live reload)
    {"after_pass": 5, "close": true}                    as if the window's close box was hit
    {"after_pass": 5, "quit": true}                     end the viewer

File names are relative to the viewer's save folder. Unknown keys are errors that name the
line, like the scene loader's.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from beamviz.errors import BeamvizInputError

ACTIONS = ("key", "mouse_drag", "scroll", "resize", "screenshot", "dump", "write_scene", "close",
           "quit")
BUTTONS = ("left", "right", "middle")
MODIFIERS = ("shift", "ctrl", "alt")
_EXTRA = {"mouse_drag": ("button", "mods")}


class ScriptError(BeamvizInputError):
    """A malformed script line; the message names the file and line."""


@dataclass(frozen=True)
class ScriptEvent:
    """One scripted event.

    after_pass : passes of the current progression to wait for.
    action : one of ACTIONS.
    value : the action's argument (key name, (dx, dy), scroll amount, (w, h), file name, True).
    button : for mouse_drag: "left", "right" or "middle".
    mods : modifier names held (shift, ctrl, alt).
    line : 1-based line in the script file (for messages).
    """

    after_pass: int
    action: str
    value: Any
    button: str = "left"
    mods: frozenset[str] = field(default_factory=frozenset)
    line: int = 0


def split_key(text: str) -> tuple[str, frozenset[str]]:
    """"shift+E" -> ("E", {"shift"}); key names are upper-cased ("f1" -> "F1")."""
    *mods, key = text.split("+")
    bad = [mod for mod in mods if mod.lower() not in MODIFIERS]
    if not key or bad:
        raise ValueError(f"bad key {text!r}: modifiers are {', '.join(MODIFIERS)}")
    return key.upper(), frozenset(mod.lower() for mod in mods)


def _number_pair(value: Any, what: str) -> tuple[float, float]:
    if (not isinstance(value, list) or len(value) != 2
            or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in value)):
        raise ValueError(f"{what} must be a list of two numbers, got {value!r}")
    return float(value[0]), float(value[1])


def parse_event(obj: Any, line: int = 0) -> ScriptEvent:
    """Check one decoded JSON object and turn it into a ScriptEvent (ValueError if bad)."""
    if not isinstance(obj, dict):
        raise ValueError(f"each line must be a JSON object, got {type(obj).__name__}")
    after = obj.get("after_pass", 0)
    if not isinstance(after, int) or isinstance(after, bool) or after < 0:
        raise ValueError(f"after_pass must be an integer ≥ 0, got {after!r}")
    actions = [k for k in ACTIONS if k in obj]
    if len(actions) != 1:
        raise ValueError(f"give exactly one of {', '.join(ACTIONS)} (found {actions or 'none'})")
    action = actions[0]
    allowed = {"after_pass", action, *_EXTRA.get(action, ())}
    unknown = sorted(set(obj) - allowed)
    if unknown:
        raise ValueError(f"unknown key {unknown[0]!r} for a {action} event "
                         f"(allowed: {', '.join(sorted(allowed))})")
    value = obj[action]
    button, mods = "left", frozenset()
    if action == "key":
        if not isinstance(value, str):
            raise ValueError(f"key must be a string such as \"S\" or \"shift+E\", got {value!r}")
        value, mods = split_key(value)
    elif action == "mouse_drag":
        value = _number_pair(value, "mouse_drag")
        button = obj.get("button", "left")
        if button not in BUTTONS:
            raise ValueError(f"button must be one of {', '.join(BUTTONS)}, got {button!r}")
        raw_mods = obj.get("mods", [])
        if not isinstance(raw_mods, list) or any(x not in MODIFIERS for x in raw_mods):
            raise ValueError(f"mods must be a list drawn from {', '.join(MODIFIERS)}")
        mods = frozenset(raw_mods)
    elif action == "scroll":
        if not isinstance(value, int | float) or isinstance(value, bool):
            raise ValueError(f"scroll must be a number, got {value!r}")
        value = float(value)
    elif action == "resize":
        w, h = _number_pair(value, "resize")
        if w < 1 or h < 1 or w != int(w) or h != int(h):
            raise ValueError(f"resize must be two positive integers, got {value!r}")
        value = (int(w), int(h))
    elif action in ("screenshot", "dump", "write_scene"):
        if not isinstance(value, str) or not value or Path(value).is_absolute():
            raise ValueError(f"{action} must be a file name relative to the save folder")
    elif value is not True:
        raise ValueError(f"{action} must be true, got {value!r}")
    return ScriptEvent(after, action, value, button, mods, line)


def parse_script(text: str, source: str = "<script>") -> list[ScriptEvent]:
    """All events of a script's text, in order (ScriptError names the bad line)."""
    events = []
    for number, raw in enumerate(text.splitlines(), start=1):
        stripped = raw.strip()
        if not stripped or stripped.startswith("#"):
            continue
        try:
            events.append(parse_event(json.loads(stripped), number))
        except (json.JSONDecodeError, ValueError) as err:
            raise ScriptError(f"{source}:{number}: {err}") from None
    return events


def load_script(path: str | os.PathLike) -> list[ScriptEvent]:
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as err:
        raise ScriptError(f"{path}: cannot read the script ({err.strerror})") from None
    return parse_script(text, str(path))


class ScriptPlayer:
    """Hands out the events whose pass condition holds, in order."""

    def __init__(self, events: list[ScriptEvent]) -> None:
        self.events = list(events)
        self.position = 0

    @property
    def finished(self) -> bool:
        return self.position >= len(self.events)

    def due(self, passes: int) -> ScriptEvent | None:
        """The next event if `passes` (of the current progression) satisfies it."""
        if self.finished or self.events[self.position].after_pass > passes:
            return None
        event = self.events[self.position]
        self.position += 1
        return event
