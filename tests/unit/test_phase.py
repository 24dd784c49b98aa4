"""Henyey–Greenstein: evaluation against the textbook formula, normalisation, and a chi²
test of sampling against the pdf."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import integrate, stats

from beamviz.shoot.phase import hg_eval, hg_sample, hg_sample_cos, one_minus_cos
from tests.analytic import hg

G_VALUES = [-0.9, -0.3, 1e-6, 0.3, 0.9, 0.99]


@pytest.mark.parametrize("g", G_VALUES)
def test_eval_matches_textbook_and_integrates_to_one(g):
    cos = np.linspace(-1, 1, 1001)
    # Below |g| = 1e-3 the phase is taken as isotropic; HG differs from 1/4π by at most
    # 3|g| + O(g²) there, which bounds the tolerance.
    rtol = 4 * abs(g) if abs(g) < 1e-3 else 1e-9
    np.testing.assert_allclose(hg_eval(1 - cos, g), hg(cos, g), rtol=rtol)
    total, _ = integrate.quad(lambda c: 2 * np.pi * float(hg_eval(1 - c, g)), -1, 1,
                              points=[1 - 1e-3, 1 - 1e-5], limit=500)
    assert total == pytest.approx(1.0, rel=1e-6)


def test_stable_near_forward_peak():
    # At g = 0.999 and 1 - cos = 1e-9 the naive 1 + g² - 2g cos loses digits; the stable form
    # must agree with the exact value computed from (1-g)² + 2g(1-cos) in long double.
    g, omc = 0.999, 1e-9
    exact = (1 - g * g) / (4 * np.pi * ((1 - g) ** 2 + 2 * g * omc) ** 1.5)
    assert float(hg_eval(np.array(omc), g)) == pytest.approx(exact, rel=1e-12)
    a = np.array([[0.0, 0.0, 1.0]])
    b = np.array([[np.sin(1e-5), 0.0, np.cos(1e-5)]])
    assert float(one_minus_cos(a, b)[0]) == pytest.approx(1 - np.cos(1e-5), rel=1e-9)


@pytest.mark.parametrize("g", G_VALUES)
def test_sampling_matches_pdf_chi2(g):
    rng = np.random.default_rng(3)
    n, bins = 200000, 40
    # Bin in the CDF-uniform variable so every bin has a healthy expected count.
    edges = hg_sample_cos(np.full(bins + 1, g), np.linspace(0, 1, bins + 1))
    edges[0], edges[-1] = -1.0, 1.0
    cos = hg_sample_cos(np.full(n, g), rng.random(n))
    observed, _ = np.histogram(cos, np.sort(edges))
    expected = np.array([
        integrate.quad(lambda c: 2 * np.pi * hg(c, g), lo, hi)[0]
        for lo, hi in zip(np.sort(edges)[:-1], np.sort(edges)[1:], strict=True)
    ]) * n
    chi2 = np.sum((observed - expected) ** 2 / expected)
    assert stats.chi2.sf(chi2, bins - 1) > 1e-4, chi2


def test_sampled_directions_are_unit_and_centred_on_incoming():
    rng = np.random.default_rng(5)
    wi = rng.normal(size=(5000, 3))
    wi /= np.linalg.norm(wi, axis=1, keepdims=True)
    wo = hg_sample(wi, np.full(5000, 0.7), rng.random(5000), rng.random(5000))
    np.testing.assert_allclose(np.linalg.norm(wo, axis=1), 1.0, atol=1e-12)
    # E[cos] = g for HG.
    assert np.mean(np.sum(wi * wo, axis=1)) == pytest.approx(0.7, abs=0.01)
