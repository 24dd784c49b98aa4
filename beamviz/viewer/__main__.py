"""`python -m beamviz.viewer SCENE [--script FILE] ...`: the viewer without the main CLI."""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

from beamviz.errors import BeamvizInputError

EXIT_INPUT = 2


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m beamviz.viewer",
                                     description="interactive progressive photon beams viewer")
    parser.add_argument("scene", type=Path, help="scene file (TOML)")
    parser.add_argument("--script", type=Path, help="timed input events, JSON lines")
    parser.add_argument("--save-dir", type=Path, default=Path("."),
                        help="where S, screenshots and dumps write (default: .)")
    parser.add_argument("--width", type=int, help="film width, pixels")
    parser.add_argument("--height", type=int, help="film height, pixels")
    parser.add_argument("--beams-per-pass", type=int, help="light paths per pass")
    parser.add_argument("--zoom", type=int, help="window pixels per film pixel")
    parser.add_argument("--max-passes", type=int, help="stop shooting after this many passes")
    parser.add_argument("--hidden", action="store_true", help="do not show the window")
    parser.add_argument("--preview-divisor", type=int, default=2,
                        help="while the camera moves, render a film this many times smaller "
                             "each way (1: always full resolution; default 2)")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="beamviz: %(message)s")
    from beamviz.viewer.app import run_viewer

    try:
        return run_viewer(args.scene, width=args.width, height=args.height, script=args.script,
                          save_dir=args.save_dir, beams_per_pass=args.beams_per_pass,
                          zoom=args.zoom, max_passes=args.max_passes, visible=not args.hidden,
                          preview_divisor=args.preview_divisor)
    except BeamvizInputError as err:
        print(f"beamviz: error: {err}", file=sys.stderr)
        return EXIT_INPUT


if __name__ == "__main__":
    sys.exit(main())
