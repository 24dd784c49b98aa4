"""`python -m beamviz.viewer SCENE ...`: the same as `beamviz view SCENE ...` (one parser,
so the two never disagree on a flag)."""

from __future__ import annotations

import sys


def main(argv: list[str] | None = None) -> int:
    from beamviz.cli import main as beamviz_main

    return beamviz_main(["view", *(sys.argv[1:] if argv is None else argv)])


if __name__ == "__main__":
    sys.exit(main())
