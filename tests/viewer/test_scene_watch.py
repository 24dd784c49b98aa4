"""Live reload's file watching: only new content loads, a broken edit is reported once."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

from beamviz.viewer.scene_watch import POLL_S, SceneWatcher, file_sha256
from tests.viewer.conftest import SCENE


class FakeClock:
    def __init__(self) -> None:
        self.now = 10.0

    def __call__(self) -> float:
        return self.now


def _save(path: Path, text: str, clock: FakeClock) -> None:
    """An editor's save: new bytes and a new modification time."""
    path.write_text(text)
    stat = path.stat()
    os.utime(path, ns=(stat.st_atime_ns, stat.st_mtime_ns + 1_000_000_000))
    clock.now += POLL_S


def test_watcher_loads_new_content_and_reports_a_broken_edit_once(tmp_path) -> None:
    scene = tmp_path / "scene.toml"
    shutil.copy(SCENE, scene)
    original = scene.read_text()
    clock = FakeClock()
    watcher = SceneWatcher(scene, file_sha256(scene), clock=clock)
    assert watcher.check() is None
    _save(scene, original, clock)  # touched, same bytes: nothing to do
    assert watcher.check() is None

    _save(scene, original.replace("g = 0.3", "g = 2.0"), clock)
    broken = watcher.check()
    assert broken.scene is None and broken.error.startswith(f"{scene}: medium[0].g")
    assert "\n" not in broken.error
    _save(scene, original.replace("g = 0.3", "g = 2.0"), clock)
    assert watcher.check() is None  # the same broken content: said once

    _save(scene, original.replace("g = 0.3", "g = 0.5"), clock)
    fixed = watcher.check()
    assert fixed.error == "" and fixed.scene.media[0].g == 0.5
    assert fixed.sha256 == file_sha256(scene)
    # Same size, and maybe the same modification time: only `now` compares the bytes.
    stat = scene.stat()
    scene.write_text(original.replace("g = 0.3", "g = 0.6"))
    os.utime(scene, ns=(stat.st_atime_ns, stat.st_mtime_ns))
    clock.now += POLL_S
    assert watcher.check() is None
    assert watcher.check(now=True).scene.media[0].g == 0.6


def test_watcher_polls_at_most_every_poll_interval(tmp_path) -> None:
    scene = tmp_path / "scene.toml"
    shutil.copy(SCENE, scene)
    clock = FakeClock()
    watcher = SceneWatcher(scene, file_sha256(scene), clock=clock)
    _save(scene, scene.read_text().replace("g = 0.3", "g = 0.4"), clock)
    clock.now -= 0.5 * POLL_S  # too soon after the last look
    assert watcher.check() is None
    clock.now += POLL_S
    assert watcher.check().scene.media[0].g == 0.4
