"""Per-pass random streams: pass i draws from (base seed, i) whatever ran before it; one
draw from a stream cut into ranges that threads draw in parallel (`SplitDraws`); and
counter-based numbers, one stream per light path and wavefront step (`path_stream`,
`path_uniform`), which any thread can draw for any path in any order, and only those a path
needs (the shooter's steps, and delta tracking's tentative collisions, whose count per path
is not known in advance)."""

from __future__ import annotations

import math

import numba
import numpy as np

# Stream purposes, so the shooter, the camera jitter, camera-side estimator sampling, the
# deep shadow maps, the lens sample, the CPU reference's shadow-ray marching phase and the
# Fresnel choices of the specular camera paths of one pass never share numbers.
STREAM_SHOOT, STREAM_CAMERA, STREAM_ESTIMATOR, STREAM_SHADOW_MAP, STREAM_LENS = 0, 1, 2, 3, 4
STREAM_LIGHT_MAPS = 5
STREAM_SHADOW_RAYS = 6
STREAM_CAMERA_PATHS = 7
STREAM_PATHS = 8  # the light paths' steps: counter-based, one stream per path and step


def pass_key(seed: int, pass_index: int, stream: int) -> int:
    """A 64-bit key for one purpose of one pass, the root of its counter-based streams."""
    return int(np.random.SeedSequence([seed, pass_index, stream]).generate_state(1, np.uint64)[0])


# SplitMix64 (Steele, Lea and Flood 2014): a Weyl sequence of this increment through a
# 64-bit finaliser, whose outputs pass BigCrush; counter-based, so number j of a stream is
# one function call away.
_GAMMA = np.uint64(0x9E3779B97F4A7C15)
_MIX1 = np.uint64(0xBF58476D1CE4E5B9)
_MIX2 = np.uint64(0x94D049BB133111EB)
_TO_UNIT = 2.0 ** -53


@numba.njit(cache=True, inline="always")
def _mix(x):
    x = (x ^ (x >> np.uint64(30))) * _MIX1
    x = (x ^ (x >> np.uint64(27))) * _MIX2
    return x ^ (x >> np.uint64(31))


@numba.njit(cache=True, inline="always")
def path_stream(key, path, step):
    """The stream of light path `path` (its index in the pass) in wavefront step `step`
    (< 2²⁴) of the pass whose key is `key` (`pass_key`)."""
    return _mix(np.uint64(key) ^ _mix((np.uint64(path) << np.uint64(24)) | np.uint64(step)))


@numba.njit(cache=True, inline="always")
def path_uniform(stream, j):
    """Number j (0, 1, ...) of `stream`, uniform in [0, 1) with 53 random bits."""
    x = _mix(stream + (np.uint64(j) + np.uint64(1)) * _GAMMA)
    return float(x >> np.uint64(11)) * _TO_UNIT


@numba.njit(cache=True, inline="always")
def path_exponential(stream, j):
    """-log(1 - u) of number j of `stream`: an exponential variate of rate 1. 1 - u is exact
    (u is a multiple of 2⁻⁵³ in [0, 1)), so `log` gives what `log1p(-u)` would, within an
    ulp, at 40 % of its cost."""
    return -math.log(1.0 - path_uniform(stream, j))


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
