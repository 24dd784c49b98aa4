"""Atomic file replacement: write beside the target, then rename over it.

An existing output is only ever replaced by a complete file, and an interrupted write leaves
nothing half written.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Callable
from pathlib import Path


def write_atomically(path: str | os.PathLike, write: Callable[[str], None]) -> None:
    """Call `write(temp_path)` for a temporary file in the target's folder, then rename it to
    `path`. The temporary keeps the target's suffix so format-sniffing writers still work."""
    path = Path(path)
    temp = path.with_name(f".{path.stem}.partial{os.getpid()}{path.suffix}")
    try:
        write(str(temp))
        os.replace(temp, path)
    finally:
        with contextlib.suppress(OSError):  # never mask the write's own error
            temp.unlink()
