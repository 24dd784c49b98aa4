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
hwm_before = _status_mb("VmHWM")
block = np.ones(256 * 2**20 // 8)
print(before, hwm_before, peak_rss_mb(), _status_mb("VmHWM"), _status_mb("VmRSS"))
"""


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc/self/status")
def test_peak_rss_is_the_kernels_high_water_mark() -> None:
    # The kernel's own peak (VmHWM) is the independent answer; a 256 MB array touched page by
    # page must raise both by about its size. A fresh process, so that no earlier test's
    # peak hides the rise.
    root = Path(__file__).resolve().parents[2]
    out = subprocess.run([sys.executable, "-c", _PROBE], cwd=root, check=True,
                         capture_output=True, text=True).stdout
    before, hwm_before, after, hwm_after, rss = map(float, out.split())
    assert abs(before - hwm_before) < 2.0
    assert abs(after - hwm_after) < 2.0
    assert after >= rss - 2.0
    assert after - before > 200
