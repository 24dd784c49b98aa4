"""Tests of beamviz.bench's memory report (the throughput numbers are measured, not tested:
BENCHMARKS.md)."""

from __future__ import annotations

import sys

import numpy as np
import pytest

from beamviz.bench import peak_rss_mb


def _status_mb(key: str) -> float:
    for line in open("/proc/self/status"):
        if line.startswith(key + ":"):
            return int(line.split()[1]) / 1024
    raise KeyError(key)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc/self/status")
def test_peak_rss_is_the_kernels_high_water_mark() -> None:
    # The kernel's own peak (VmHWM) is the independent answer; a 256 MB array touched page by
    # page must raise both by about its size.
    before = peak_rss_mb()
    assert abs(before - _status_mb("VmHWM")) < 2.0
    block = np.ones(256 * 2**20 // 8)
    after = peak_rss_mb()
    assert abs(after - _status_mb("VmHWM")) < 2.0
    assert after >= _status_mb("VmRSS") - 2.0
    assert after - before > 200 or before > _status_mb("VmRSS") + 256
    del block
