"""The interactive viewer (`beamviz view`): a glfw window showing the progressive average.

Modules: app (run_viewer and the loop), pipeline (the shooter worker thread), controller
(state, input rules, overlay text; no GL), camera_control (orbit/pan/dolly/fly), script
(timed input), window (glfw input), display and overlay (the two GL passes it adds), font
(the overlay's glyph atlas). See docs/viewer.md.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from pathlib import Path

__all__ = ["run_viewer"]


def run_viewer(scene_path: Path, **kwargs) -> int:
    """See `beamviz.viewer.app.run_viewer` (imported lazily: it pulls in moderngl)."""
    from beamviz.viewer.app import run_viewer as run

    return run(scene_path, **kwargs)
