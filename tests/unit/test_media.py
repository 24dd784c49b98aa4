"""Free-flight sampling: chi² against the spectral-MIS pdf, and unbiased throughput weights."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from scipy import stats

from beamviz.shoot.media import (
    box_span,
    collision_weight,
    pass_through_weight,
    sample_free_flight,
    slab_span,
)

SIGMA_T = np.array([0.5, 1.0, 2.5])
SIGMA_S = np.array([0.4, 0.5, 2.0])


def _mis_cdf(d):
    return 1 - np.mean(np.exp(-np.outer(d, SIGMA_T)), axis=1)


def test_chromatic_distances_follow_the_channel_averaged_pdf():
    rng = np.random.default_rng(11)
    n = 300000
    sig = np.tile(SIGMA_T, (n, 1))
    d = sample_free_flight(sig, np.zeros(n, bool), rng.random(n), rng.random(n))
    edges = np.concatenate([np.linspace(0, 6, 61), [np.inf]])
    observed, _ = np.histogram(d, edges)
    expected = np.diff(np.concatenate([_mis_cdf(edges[:-1]), [1.0]])) * n
    chi2 = np.sum((observed - expected) ** 2 / expected)
    assert stats.chi2.sf(chi2, len(observed) - 1) > 1e-4, chi2


def test_grey_distances_are_exponential():
    rng = np.random.default_rng(12)
    n = 200000
    d = sample_free_flight(np.full((n, 3), 2.0), np.ones(n, bool), rng.random(n), rng.random(n))
    assert stats.kstest(d, "expon", args=(0, 0.5)).pvalue > 1e-4


@pytest.mark.parametrize("segment", [0.3, 1.0, 4.0])
def test_weights_are_unbiased_per_channel(segment):
    # E[w 1(d < L)] = (σs/σt)(1 - e^{-σt L}) and E[w 1(d ≥ L)] = e^{-σt L} in every channel.
    rng = np.random.default_rng(13)
    n = 400000
    sig_t, sig_s = np.tile(SIGMA_T, (n, 1)), np.tile(SIGMA_S, (n, 1))
    grey = np.zeros(n, bool)
    d = sample_free_flight(sig_t, grey, rng.random(n), rng.random(n))
    hit = d < segment
    w_collide = collision_weight(sig_t[hit], sig_s[hit], grey[hit], d[hit])
    w_pass = pass_through_weight(sig_t[~hit], grey[~hit], np.full((~hit).sum(), segment))
    np.testing.assert_allclose(w_collide.sum(0) / n,
                               SIGMA_S / SIGMA_T * (1 - np.exp(-SIGMA_T * segment)), rtol=0.02)
    np.testing.assert_allclose(w_pass.sum(0) / n, np.exp(-SIGMA_T * segment), rtol=0.02)


def test_thick_medium_weights_stay_finite():
    sig_t = np.array([[1e3, 1.0, 5e2]])
    w = collision_weight(sig_t, sig_t * 0.9, np.array([False]), np.array([50.0]))
    assert np.all(np.isfinite(w)) and np.all(w >= 0)
    w = pass_through_weight(sig_t, np.array([False]), np.array([50.0]))
    assert np.all(np.isfinite(w)) and np.all(w >= 0)


def test_the_compiled_slab_test_is_box_span():
    """`slab_span` three times is `box_span` on the box [0, 1]³, edge cases included: along
    x, origins outside, inside and on either face, with directions ±0 (parallel to the
    slab), ±1 and inf; then random rays."""
    cases = np.array(list(itertools.product([-1.0, -0.0, 0.0, 0.5, 1.0, 2.0],
                                            [0.0, -0.0, 1.0, -1.0, np.inf])))
    rng = np.random.default_rng(4)
    origins = np.concatenate([np.c_[cases[:, 0], np.full((len(cases), 2), 0.5)],
                              rng.normal(size=(200, 3))])
    directions = np.concatenate([np.c_[cases[:, 1], np.zeros((len(cases), 2))],
                                 rng.normal(size=(200, 3))])
    lo, hi = np.zeros((len(origins), 3)), np.ones((len(origins), 3))
    with np.errstate(invalid="ignore"):
        near, far = box_span(lo, hi, origins, directions)
    for i in range(len(origins)):
        got = (-np.inf, np.inf)
        for k in range(3):
            got = slab_span(*got, 0.0, 1.0, origins[i, k], directions[i, k])
        assert got == (near[i], far[i]), (origins[i], directions[i])
