"""Tests of beamviz.bench's memory report (the throughput numbers are measured, not tested:
BENCHMARKS.md)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest


def _status_mb(key: str) -> float:
    for line in open("/proc/self/status"):
        if line.startswith(key + ":"):
            return int(line.split()[1]) / 1024
    raise KeyError(key)


_PROBE = """
import numpy as np
from beamviz.bench import peak_rss_mb
from tests.unit.test_bench import _status_mb
before = peak_rss_mb()
rss_before = _status_mb("VmRSS")
block = np.ones(256 * 2**20 // 8)
print(before, rss_before, peak_rss_mb(), _status_mb("VmRSS"))
"""


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc/self/status")
def test_peak_rss_is_the_kernels_high_water_mark() -> None:
    # The resident set itself (VmRSS) is the independent answer: the peak is never below
    # it, and a 256 MB array touched page by page raises it by about its size. A fresh
    # process, so that no earlier test's peak hides the rise (and the child of this large
    # test process shows that the parent's memory does not count).
    root = Path(__file__).resolve().parents[2]
    out = subprocess.run([sys.executable, "-c", _PROBE], cwd=root, check=True,
                         capture_output=True, text=True).stdout
    before, rss_before, after, rss_after = map(float, out.split())
    assert rss_before - 2.0 <= before < rss_before + 150
    assert after >= rss_after - 2.0
    assert after - before > 200
