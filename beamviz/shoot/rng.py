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


class SplitDraws:
    """A generator drawn from by ranges in parallel: `split(ranges, width)` gives each range
    [lo, hi) of a draw of (n, width) numbers a generator that yields that range's rows:
    the numbers from lo·width on of those `rng.random((n, width))` would give (the first
    range's is `rng` itself: PCG64 makes one double of each 64-bit output, and `advance`
    skips outputs). After the ranges' draws, `done` puts `rng` where the one draw would
    have left it. So each thread draws its own range's numbers, and the stream is the
    same as one draw's."""

    def __init__(self, rng: np.random.Generator) -> None:
        self.rng = rng
        self._spare: list[np.random.Generator] = []

    def split(self, ranges, width: int) -> list[np.random.Generator]:
        """One generator per range of `ranges`, which cut [0, n) in order."""
        if len(ranges) == 1:
            return [self.rng]
        while len(self._spare) < len(ranges) - 1:
            self._spare.append(np.random.Generator(np.random.PCG64()))
        start = self.rng.bit_generator.state
        for gen, (lo, _) in zip(self._spare, ranges[1:], strict=False):
            gen.bit_generator.state = start
            gen.bit_generator.advance(width * lo)
        return [self.rng, *self._spare[:len(ranges) - 1]]

    def done(self, ranges, width: int) -> None:
        """After the ranges' draws: `rng` past all of them (it drew the first range's)."""
        if len(ranges) > 1:
            self.rng.bit_generator.advance(width * (ranges[-1][1] - ranges[0][1]))
