"""Per-pass random streams: pass i draws from (base seed, i) whatever ran before it; and
counter-based numbers, one stream per light path and wavefront step (`path_stream`,
`path_uniform`), which any thread can draw for any path in any order, and only those a path
needs (the shooter's emission and steps, and delta tracking's tentative collisions, whose
count per path is not known in advance)."""

from __future__ import annotations

import math

import numba
import numpy as np

# Stream purposes, so the shooter, the camera jitter, camera-side estimator sampling, the
# deep shadow maps, the lens sample, the CPU reference's shadow-ray marching phase and the
# Fresnel choices of the specular camera paths of one pass never share numbers.
STREAM_CAMERA, STREAM_ESTIMATOR, STREAM_SHADOW_MAP, STREAM_LENS = 1, 2, 3, 4
STREAM_LIGHT_MAPS = 5
STREAM_SHADOW_RAYS = 6
STREAM_CAMERA_PATHS = 7
STREAM_PATHS = 8  # the light paths: counter-based, one stream per path and step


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


# The step index of a light path's emission: past every wavefront step (shooter.MAX_STEPS).
EMISSION_STEP = (1 << 24) - 1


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


def pass_rng(seed: int, pass_index: int, stream: int) -> np.random.Generator:
    """The generator for one purpose of one pass (PCG64 from a SeedSequence)."""
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence([seed, pass_index, stream])))
