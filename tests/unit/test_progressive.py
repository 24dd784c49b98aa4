"""Kernels integrate to one; the radius schedule matches the recurrence and its asymptote."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import integrate

from beamviz.estimators.bb1d import kernel_1d
from beamviz.progressive import RADIUS_MIN, RunningAverage, radius_at


@pytest.mark.parametrize("kernel", ["box", "epanechnikov"])
@pytest.mark.parametrize("r", [1e-4, 0.02, 3.0])
def test_kernels_integrate_to_one(kernel, r):
    total, _ = integrate.quad(lambda u: float(kernel_1d(np.array(u), r, kernel)), -2 * r, 2 * r,
                              points=[-r, r])
    assert total == pytest.approx(1.0, rel=1e-9)


@pytest.mark.parametrize("dimension", [1, 2, 3])
@pytest.mark.parametrize("alpha", [0.3, 0.8, 1.0])
def test_schedule_matches_recurrence(alpha, dimension):
    r = 0.5
    for i in range(1, 2000):
        assert radius_at(i, 0.5, alpha, dimension) == pytest.approx(r, rel=1e-10)
        r = (r**dimension * (i + alpha) / (i + 1)) ** (1 / dimension)


def test_schedule_asymptote_and_floor():
    # r_i^D ≈ r_1^D i^{α-1}/Γ(1+α) for large i (docs/theory.md §3.1).
    i, alpha = 10**6, 0.8
    assert radius_at(i, 1.0, alpha) == pytest.approx(i ** (alpha - 1) / math.gamma(1 + alpha),
                                                     rel=1e-5)
    assert radius_at(10**9, 1e-6, 0.1) == RADIUS_MIN
    assert radius_at(50, 0.1, 1.0) == 0.1
    with pytest.raises(ValueError):
        radius_at(0, 0.1, 0.8)


def test_running_average_holds_low_bits():
    avg = RunningAverage((1,))
    rng = np.random.default_rng(1)
    values = 1e3 + rng.random(10000)
    for v in values:
        avg.add(np.array([v]))
    assert avg.mean[0] == pytest.approx(np.mean(values.astype(np.longdouble)), rel=1e-14)
