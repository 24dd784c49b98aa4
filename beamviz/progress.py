"""The progress bar of every long loop (render, compare, converge, reference, bench).

One place decides how it looks and when it shows: on a terminal it redraws in place; when
stderr is not a terminal (a log file, CI) it stays silent rather than writing a carriage
return per update, and `quiet` turns it off altogether (the commands still print their
summary).
"""

from __future__ import annotations

import sys

from tqdm import tqdm


def progress_bar(total: float | None, *, desc: str, unit: str, quiet: bool = False,
                 initial: float = 0) -> tqdm:
    # disable=None is tqdm's "off unless the stream is a terminal".
    return tqdm(total=total, initial=initial, desc=desc, unit=unit, file=sys.stderr,
                disable=True if quiet else None, dynamic_ncols=True)
