"""The counter-based per-path numbers (shoot/rng.py)."""

from __future__ import annotations

import numpy as np

from beamviz.shoot.rng import path_exponential, path_stream, path_uniform


def test_path_exponential_is_minus_log1p_of_the_uniform_within_an_ulp():
    """-log(1 - u) against -log1p(-u) of the same number, and the mean of an exponential of
    rate 1 (its standard deviation is 1)."""
    n = 20_000
    u = np.empty(n)
    e = np.empty(n)
    for k in range(n):
        stream = np.uint64(path_stream(np.uint64(12345), k, 7))
        u[k] = path_uniform(stream, 3)
        e[k] = path_exponential(stream, 3)
    expected = -np.log1p(-u)
    assert np.all(np.abs(e - expected) <= np.spacing(expected))
    assert abs(e.mean() - 1.0) < 4.0 / np.sqrt(n)
