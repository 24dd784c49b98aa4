"""Per-pass random streams: pass i draws from (base seed, i) whatever ran before it."""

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
