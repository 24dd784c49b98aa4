"""Up-front memory estimate of a render, so an impossible request is refused before it
starts instead of running out of memory half way."""

from __future__ import annotations

import os

from beamviz.errors import BeamvizInputError
from beamviz.scene.model import Scene

# Bytes per pixel: float64 sum and pass image, the camera walk (boundaries, media, optical
# depth), GPU targets and textures.
BYTES_PER_PIXEL = 8 * 3 * 3 + 9 * (8 + 8 + 24) + 16 * 12
# Bytes per light path: the wavefront state (about 30 float64) plus its beams (about 3 per
# path at 88 bytes) and their packed GPU copy.
BYTES_PER_PATH = 30 * 8 + 3 * (88 + 72) + 64
# The CPU estimator's chunk of pixel-beam pairs (a dozen float64 arrays of 2^21 entries).
FIXED_BYTES = 12 * 8 * (1 << 21) + 256 * 2**20


def estimate_bytes(scene: Scene) -> int:
    pixels = scene.film.width * scene.film.height
    return pixels * BYTES_PER_PIXEL + scene.render.beams_per_pass * BYTES_PER_PATH + FIXED_BYTES


def available_bytes() -> int:
    """Memory available now (MemAvailable), or physical memory where that is unknown."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")


def _gib(n: int) -> str:
    return f"{n / 2**30:.1f}" if n < 2**80 else f"{n >> 30}"  # float() of n may overflow


def check_memory(scene: Scene) -> None:
    need, have = estimate_bytes(scene), available_bytes()
    if need * 5 > have * 4:  # integers: no overflow for any request
        raise BeamvizInputError(
            f"{scene.source}: this render needs about {_gib(need)} GiB "
            f"({scene.film.width}×{scene.film.height} pixels, {scene.render.beams_per_pass} "
            f"light paths per pass) but only {_gib(have)} GiB is available; lower "
            "the resolution or beams_per_pass")
