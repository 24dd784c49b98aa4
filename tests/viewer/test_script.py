"""Script files: each action parses, bad lines are named, events wait for their pass."""

from __future__ import annotations

import pytest

from beamviz.viewer.script import ScriptError, ScriptPlayer, load_script, parse_script


def test_every_action_parses() -> None:
    events = parse_script("\n".join([
        '# a comment, then a blank line',
        '',
        '{"after_pass": 3, "key": "S"}',
        '{"after_pass": 1, "key": "shift+e"}',
        '{"after_pass": 2, "mouse_drag": [10, -4.5], "button": "right", "mods": ["ctrl"]}',
        '{"scroll": -2}',
        '{"after_pass": 2, "resize": [320, 240]}',
        '{"after_pass": 2, "screenshot": "a.png"}',
        '{"after_pass": 2, "dump": "state.json"}',
        '{"after_pass": 2, "write_scene": "edit.toml"}',
        '{"after_pass": 4, "close": true}',
        '{"after_pass": 5, "quit": true}',
    ]))
    assert [e.action for e in events] == ["key", "key", "mouse_drag", "scroll", "resize",
                                          "screenshot", "dump", "write_scene", "close",
                                          "quit"]
    assert events[0].value == "S" and events[0].line == 3
    assert events[1].value == "E" and events[1].mods == {"shift"}
    assert events[2].value == (10.0, -4.5) and events[2].button == "right"
    assert events[2].mods == {"ctrl"}
    assert events[3].after_pass == 0 and events[3].value == -2.0
    assert events[4].value == (320, 240)


@pytest.mark.parametrize("line, message", [
    ('{"after_pass": 1}', "exactly one of"),
    ('{"key": "S", "quit": true}', "exactly one of"),
    ('{"key": "S", "button": "left"}', "unknown key 'button'"),
    ('{"after_pass": -1, "key": "S"}', "after_pass must be an integer"),
    ('{"after_pass": 1.5, "key": "S"}', "after_pass must be an integer"),
    ('{"key": "hyper+S"}', "bad key"),
    ('{"mouse_drag": [1]}', "two numbers"),
    ('{"mouse_drag": [1, 2], "button": "fourth"}', "button must be"),
    ('{"resize": [0, 10]}', "positive integers"),
    ('{"screenshot": "/abs.png"}', "relative"),
    ('{"write_scene": 3}', "relative"),
    ('{"quit": false}', "must be true"),
    ('[1, 2]', "JSON object"),
    ('{"key": ', "Expecting value"),
])
def test_bad_lines_are_named(line: str, message: str) -> None:
    with pytest.raises(ScriptError, match=message) as info:
        parse_script('{"key": "H"}\n' + line, "demo.jsonl")
    assert str(info.value).startswith("demo.jsonl:2: ")


def test_missing_file_is_an_input_error(tmp_path) -> None:
    with pytest.raises(ScriptError, match="cannot read"):
        load_script(tmp_path / "absent.jsonl")


def test_player_waits_for_each_events_pass_in_order() -> None:
    player = ScriptPlayer(parse_script('{"after_pass": 2, "key": "A"}\n{"key": "B"}\n'
                                       '{"after_pass": 1, "key": "C"}'))
    assert player.due(1) is None
    assert player.due(2).value == "A"
    assert player.due(0).value == "B"  # after_pass 0: at once (e.g. right after a restart)
    assert player.due(0) is None
    assert player.due(1).value == "C"
    assert player.finished and player.due(99) is None
