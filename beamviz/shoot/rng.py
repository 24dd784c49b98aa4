"""Per-pass random streams: pass i draws from (base seed, i) whatever ran before it; and
one draw from a stream cut into ranges that threads draw in parallel (`SplitDraws`)."""

from __future__ import annotations

import numpy as np

# Stream purposes, so the shooter, the camera jitter, camera-side estimator sampling, the
# deep shadow maps, the lens sample, the CPU reference's shadow-ray marching phase and the
# Fresnel choices of the specular camera paths of one pass never share numbers.
STREAM_SHOOT, STREAM_CAMERA, STREAM_ESTIMATOR, STREAM_SHADOW_MAP, STREAM_LENS = 0, 1, 2, 3, 4
STREAM_LIGHT_MAPS = 5
STREAM_SHADOW_RAYS = 6
STREAM_CAMERA_PATHS = 7


def pass_rng(seed: int, pass_index: int, stream: int = STREAM_SHOOT) -> np.random.Generator:
    """The generator for one purpose of one pass (PCG64 from a SeedSequence)."""
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence([seed, pass_index, stream])))


# Seeds the spare generators, whose states `split` then sets: a PCG64 made without one would
# gather fresh entropy from the system, 35 µs each on the VM of BENCHMARKS.md.
_SPARE_SEED = np.random.SeedSequence(0)


class SplitDraws:
    """A generator drawn from by ranges in parallel: `split(ranges, *widths)` gives each range
    [lo, hi) of n paths one generator per draw of `widths`, the draws being those of
    `rng.random((n, w))` for each w in turn: a range's generator for a draw yields that
    range's rows of it, the numbers from (the earlier draws' n·w) + lo·w on. The first
    range's first generator is `rng` itself (PCG64 makes one double of each 64-bit output,
    and `advance` skips outputs to place the others). After the ranges' draws, `done` puts
    `rng` where the draws in one thread would have left it. So each thread draws its own
    range's numbers, and the stream is the same as one thread's."""

    def __init__(self, rng: np.random.Generator) -> None:
        self.rng = rng
        self._spare: list[np.random.Generator] = []

    def split(self, ranges, *widths: int) -> list[tuple[np.random.Generator, ...]]:
        """For each range of `ranges`, which cut [0, n) in order, its generators for the
        draws of `widths`, in order."""
        if len(ranges) == 1:  # one range draws everything, in order, from rng
            return [(self.rng,) * len(widths)]
        n = ranges[-1][1]
        offsets = [sum(widths[:draw]) * n + widths[draw] * lo
                   for (lo, _) in ranges for draw in range(len(widths))]
        while len(self._spare) < len(offsets) - 1:  # its state is set below
            self._spare.append(np.random.Generator(np.random.PCG64(_SPARE_SEED)))
        start = self.rng.bit_generator.state
        gens = [self.rng]
        for gen, offset in zip(self._spare, offsets[1:], strict=False):
            gen.bit_generator.state = start
            gen.bit_generator.advance(offset)
            gens.append(gen)
        k = len(widths)
        return [tuple(gens[r * k:(r + 1) * k]) for r in range(len(ranges))]

    def done(self, ranges, *widths: int) -> None:
        """After the ranges' draws: `rng` past all of them (it drew the first range's rows of
        the first draw)."""
        if len(ranges) > 1:
            drawn = widths[0] * ranges[0][1]
            self.rng.bit_generator.advance(sum(widths) * ranges[-1][1] - drawn)
