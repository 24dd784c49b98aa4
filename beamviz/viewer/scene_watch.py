"""Live reload: watching the scene file the viewer shows, and loading what an edit saved.

`SceneWatcher.check()` runs on the main thread between passes. It costs a `stat` when the
file is unchanged: only a new modification time or size makes it read the bytes, and only
new bytes (by SHA-256, so a touch or a save of the same text does nothing) make it load
them. It returns what it found -- the new scene, or the one-line error of a broken edit,
reported once per distinct content -- and the app decides what to do with it.

Only the scene file itself is watched, not the mesh or grid files it names.
"""

from __future__ import annotations

import hashlib
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from beamviz.errors import BeamvizInputError
from beamviz.scene import model as m
from beamviz.scene.load import load_scene

POLL_S = 0.25  # the file is looked at no more often than this


def file_sha256(path: Path) -> str | None:
    """SHA-256 of the file's bytes, or None when it cannot be read."""
    try:
        return hashlib.sha256(path.read_bytes()).hexdigest()
    except OSError:
        return None  # missing (an editor's save in progress) or unreadable: load says which


@dataclass(frozen=True)
class SceneChange:
    """What an edit of the scene file brought.

    scene : the loaded scene, or None when the new content was rejected.
    error : the loader's one-line message when it was rejected, else "".
    sha256 : SHA-256 of the bytes `scene` was loaded from (None for a missing file).
    """

    scene: m.Scene | None
    error: str
    sha256: str | None


class SceneWatcher:
    """Watches `path`, whose content `sha256` is the scene shown now."""

    def __init__(self, path: Path, sha256: str | None, *,
                 clock: Callable[[], float] = time.perf_counter) -> None:
        self.path = Path(path)
        self.clock = clock
        self._seen = sha256  # the last content loaded or rejected
        self._stat = self._stat_key()
        self._polled = clock()

    def _stat_key(self) -> tuple[int, int] | None:
        try:
            st = self.path.stat()
        except OSError:
            return None
        return st.st_mtime_ns, st.st_size

    def check(self, *, now: bool = False) -> SceneChange | None:
        """The change since the last check, or None. Without `now`, at most every POLL_S
        and only after the file's time or size changed; with it, the bytes are compared
        at once (a script's edit, which may land within the file system's time step)."""
        if not now and self.clock() - self._polled < POLL_S:
            return None
        self._polled = self.clock()
        stat = self._stat_key()
        if not now and stat == self._stat:
            return None
        self._stat = stat
        digest = file_sha256(self.path)
        if digest == self._seen:
            return None
        try:
            scene = load_scene(self.path)
        except BeamvizInputError as err:
            self._seen = digest
            return SceneChange(None, str(err), digest)
        if file_sha256(self.path) != digest:  # saved again while it loaded: read it next time
            self._stat = None
            return None
        self._seen = digest
        return SceneChange(scene, "", digest)
