"""The pieces a headless render is made of, which `beamviz render` puts together: the stop
request that Ctrl-C and SIGTERM set, the per-pass bookkeeping (progress bar, live error,
checkpoints), the outputs, and the summary lines.

Each piece knows one thing; the command line decides the order. Whatever stops a render (the
last pass, the time budget, a signal, the last cluster worker gone), the passes already
averaged are written and the summary says what the image holds.
"""

from __future__ import annotations

import signal
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from beamviz.progress import progress_bar


class StopRequest:
    """SIGINT/SIGTERM handler: the first signal lets the pass in flight finish, then the
    render stops and keeps what it has; a second SIGINT drops the pass in flight."""

    def __init__(self) -> None:
        self.signal: int | None = None
        self.passes_over = False  # once the pass loop has ended, signals are only noted

    def __call__(self, signum: int, frame) -> None:
        if self.signal is not None and signum == signal.SIGINT and not self.passes_over:
            raise KeyboardInterrupt
        self.signal = self.signal or signum

    @property
    def exit_code(self) -> int:
        return 128 + (self.signal or signal.SIGINT)

    @contextmanager
    def installed(self) -> Iterator[StopRequest]:
        """Handle SIGINT and SIGTERM while the block runs; the previous handlers after."""
        previous = {s: signal.signal(s, self) for s in (signal.SIGINT, signal.SIGTERM)}
        try:
            yield self
        finally:
            for s, handler in previous.items():
                signal.signal(s, handler)


@dataclass
class PassBook:
    """What happens after every pass: the bar moves, the live error (if any) is measured,
    a checkpoint is saved every `checkpoint_every` passes; returns whether to go on."""

    renderer: Any  # a Renderer, or the cluster's stand-in with the same surface
    stop: StopRequest
    save_checkpoint: Callable[[], None]
    checkpoint_every: int
    live: Any = None  # accuracy.live.LiveError, or None
    quiet: bool = False
    total: int = 0
    desc: str = ""

    def __post_init__(self) -> None:
        self.bar = progress_bar(self.total, initial=self.renderer.average.passes, unit="pass",
                                quiet=self.quiet, desc=self.desc)

    def __call__(self, i: int) -> bool:
        if self.live is not None:
            self.live.measure(self.renderer.image)
            if self.quiet:
                if i & (i - 1) == 0:  # powers of two: a log-spaced record
                    print(f"beamviz: pass {i}: {self.live.describe()}", file=sys.stderr)
            else:
                self.bar.set_postfix_str(self.live.describe(short=True), refresh=False)
        self.bar.update(1)
        if i % self.checkpoint_every == 0:
            self.save_checkpoint()
        return self.stop.signal is None

    def close(self) -> None:
        self.bar.close()


def write_outputs(renderer, output: Path, png: Path | None, exposure: float, *,
                  estimator: str, complete: bool) -> None:
    """The EXR (with its metadata) and the optional PNG of the passes averaged so far."""
    from beamviz.output.exr import write_exr
    from beamviz.output.metadata import image_metadata
    from beamviz.output.png import write_png

    meta = image_metadata(renderer.prepared, passes=renderer.average.passes,
                          backend=renderer.backend.name, estimator=estimator,
                          complete=complete)
    write_exr(output, renderer.image, meta)
    if png is not None:
        write_png(png, renderer.image, exposure)


def summary_lines(renderer, *, prepare_s: float, render_s: float, output: Path,
                  remade_from: Path | None = None, live=None,
                  reference: Path | None = None) -> list[str]:
    """What the render did, stage by stage, and what was simulated (for stderr)."""
    done = renderer.average.passes
    c = renderer.counters.values
    stages = {"prepare": prepare_s, "shoot": c["Time/shoot s"]}
    stages.update(renderer.backend.stage_seconds)
    lines = [
        f"beamviz: {done} passes, {int(c['Shooter/beams'])} beams "
        f"({int(c['Shooter/light paths'])} light paths), {renderer.backend.name} backend, "
        f"{render_s:.2f} s: " + ", ".join(f"{k} {v:.2f} s" for k, v in stages.items())
        + f"; final radius {renderer.last_radius:.3g} m"
        + (f", surface photons' {renderer.surface_radius(done):.3g} m"
           if done and renderer.plan.surface_photons.on else "")
        + (f"; wrote {output}" if done else "; nothing written (no pass finished)")
        + (f"; remade from {remade_from}" if remade_from is not None else "")]
    if live is not None and done:
        lines.append(f"beamviz: error after {done} passes against {reference}: "
                     f"{live.describe()}")
    lines.append(f"beamviz: counters: {renderer.counters.summary()}")
    lines.append("beamviz: simulated:\n" + "\n".join(
        f"  {line}" for line in renderer.plan.describe().splitlines()))
    return lines
