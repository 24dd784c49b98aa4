"""Error metrics (beamviz/accuracy/metrics.py): definitions, the reference-noise correction
from two halves, block means, trimmed errors, regions of interest, time to error."""

from __future__ import annotations

import numpy as np
import pytest

from beamviz.accuracy import metrics


def _image(seed: int = 0, shape=(24, 32)) -> np.ndarray:
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:shape[0], 0:shape[1]]
    base = 1.0 + 0.5 * np.sin(x / 5.0) * np.cos(y / 7.0)
    return np.stack([base, 0.8 * base, 0.5 * base], axis=-1) + 0.01 * rng.random((*shape, 3))


def test_relative_errors_are_normalised_by_the_reference_energy():
    ref = _image()
    assert metrics.rel_mse(ref, ref) == 0.0
    # A uniform 10 % error gives rel RMSE 0.1 whatever the image.
    assert metrics.rel_rmse(1.1 * ref, ref) == pytest.approx(0.1)
    assert metrics.rel_mse(0.9 * ref, ref) == pytest.approx(0.01)
    # Black pixels in the reference are fine (no per-pixel division).
    ref[:4] = 0.0
    assert np.isfinite(metrics.rel_mse(ref + 0.01, ref))
    with pytest.raises(ValueError, match="black"):
        metrics.rel_mse(ref, np.zeros_like(ref))


def test_region_of_interest_limits_the_error():
    ref = _image()
    img = ref.copy()
    img[:, :16] *= 1.2  # the left half is 20 % off
    right = np.zeros(ref.shape[:2], bool)
    right[:, 16:] = True
    assert metrics.rel_rmse(img, ref, right) == 0.0
    assert metrics.rel_rmse(img, ref, ~right) == pytest.approx(0.2)
    with pytest.raises(ValueError, match="shape"):
        metrics.rel_mse(img, ref, right[:, :10])


def test_halves_estimate_the_reference_noise_without_bias():
    """Two independent noisy halves: the estimated noise of their mean matches the truth, and
    the corrected error of an image against the noisy reference matches its error against
    the noise-free truth."""
    truth = _image()
    rng = np.random.default_rng(1)
    sigma = 0.05 * truth
    errs, corrected, noise_est, noise_true = [], [], [], []
    image = truth * 1.03  # 3 % off the truth
    for _ in range(200):
        a = truth + sigma * rng.standard_normal(truth.shape)
        b = truth + sigma * rng.standard_normal(truth.shape)
        ref = 0.5 * (a + b)
        var = metrics.pixel_variance_from_halves(a, b)
        noise_est.append(metrics.noise_rel_mse(a, b))
        noise_true.append(metrics.rel_mse(ref, truth))
        errs.append(metrics.rel_mse(image, ref))
        corrected.append(metrics.corrected_rel_mse(image, ref, var))
    assert np.mean(noise_est) == pytest.approx(np.mean(noise_true), rel=0.02)
    assert np.mean(errs) > 1.5 * 0.03**2  # the raw error holds the reference's noise
    assert np.mean(corrected) == pytest.approx(metrics.rel_mse(image, truth), rel=0.02)
    # The stated resolution is the spread of the corrected error around its mean (within
    # the sampling error of 200 draws).
    spread = np.std(np.array(corrected) - np.array([metrics.rel_mse(image, truth)] * 200))
    res = metrics.correction_resolution(ref, var)
    assert 0.6 * res < spread < 1.6 * res


def test_error_report_and_live_error_agree():
    truth = _image()
    rng = np.random.default_rng(2)
    a = truth * (1 + 0.02 * rng.standard_normal(truth.shape))
    b = truth * (1 + 0.02 * rng.standard_normal(truth.shape))
    ref, var = 0.5 * (a + b), metrics.pixel_variance_from_halves(a, b)
    img = truth * 1.05
    roi = np.zeros(truth.shape[:2], bool)
    roi[5:15, 3:20] = True
    report = metrics.error_report(img, ref, var)
    live = metrics.live_error(ref, var, roi)(img)
    assert live["rel_rmse"] == pytest.approx(report.rel_rmse)
    assert live["corrected_rel_rmse"] == pytest.approx(report.corrected_rel_rmse)
    assert live["noise_rel_rmse"] == pytest.approx(report.noise_rel_rmse)
    assert live["roi_rel_rmse"] == pytest.approx(metrics.rel_rmse(img, ref, roi))
    assert report.corrected_rel_rmse == pytest.approx(0.05, rel=0.05)
    # Without halves there is nothing to correct with.
    assert set(metrics.live_error(ref)(img)) == {"rel_mse", "rel_rmse"}
    assert np.isnan(metrics.error_report(img, ref).corrected_rel_rmse)
    with pytest.raises(ValueError, match="shape"):
        metrics.live_error(ref)(img[:5])


def test_block_means_and_block_error():
    img = np.arange(4 * 6 * 3, dtype=float).reshape(4, 6, 3)
    blocks = metrics.block_means(img, 2)
    assert blocks.shape == (2, 3, 3)
    np.testing.assert_allclose(blocks[0, 0], img[:2, :2].mean(axis=(0, 1)))
    # A remainder is cropped.
    assert metrics.block_means(np.ones((5, 7, 3)), 2).shape == (2, 3, 3)
    with pytest.raises(ValueError, match="larger"):
        metrics.block_means(img, 8)
    # Pixel noise that averages out in blocks: the block error is much smaller.
    truth = _image(shape=(32, 32))
    rng = np.random.default_rng(3)
    noisy = truth * (1 + 0.1 * rng.standard_normal(truth.shape))
    assert metrics.block_rel_rmse(noisy, truth, 4) < 0.4 * metrics.rel_rmse(noisy, truth)


def test_trimmed_error_ignores_rare_fireflies():
    ref = _image()
    img = ref * 1.02
    img[3, 4] = 1e4  # one firefly
    assert metrics.rel_rmse(img, ref) > 10
    assert metrics.trimmed_rel_mse(img, ref, trim=0.01) == pytest.approx(0.02**2, rel=0.01)
    assert metrics.trimmed_rel_mse(img, ref, trim=0.0) == pytest.approx(metrics.rel_mse(img,
                                                                                        ref))
    with pytest.raises(ValueError):
        metrics.trimmed_rel_mse(img, ref, trim=1.0)


def test_mean_standard_error_of_independent_pixels():
    var = np.full((10, 20, 3), 4.0)
    np.testing.assert_allclose(metrics.mean_standard_error(var), 2.0 / np.sqrt(200))
    np.testing.assert_allclose(metrics.mean_radiance(np.ones((2, 2, 3)) * [1, 2, 3]), [1, 2, 3])


def test_parse_roi():
    assert metrics.parse_roi(None, (4, 6)) is None
    box = metrics.parse_roi("1,0,3,2", (4, 6))
    assert box.shape == (4, 6) and box.sum() == 4 and box[0, 1] and box[1, 2] and not box[2, 1]
    np.testing.assert_array_equal(metrics.parse_roi((1, 0, 3, 2), (4, 6)), box)
    surf = np.zeros((4, 6), bool)
    surf[2:] = True
    np.testing.assert_array_equal(metrics.parse_roi("medium", (4, 6), lambda: surf), ~surf)
    with pytest.raises(ValueError, match="x0,y0,x1,y1"):
        metrics.parse_roi("left half", (4, 6))
    with pytest.raises(ValueError, match="must satisfy"):
        metrics.parse_roi("0,0,7,2", (4, 6))
    with pytest.raises(ValueError, match="needs the scene"):
        metrics.parse_roi("medium", (4, 6))
    with pytest.raises(ValueError, match="every pixel"):
        metrics.parse_roi("medium", (4, 6), lambda: np.ones((4, 6), bool))


def test_time_to_error_waits_until_the_error_stays_below():
    seconds = np.array([1.0, 2.0, 3.0, 4.0, 5.0])
    errors = np.array([0.3, 0.08, 0.12, 0.06, 0.04])
    assert metrics.time_to_error(seconds, errors, 0.10) == 4.0  # not 2.0: it came back up
    assert metrics.time_to_error(seconds, errors, 0.05) == 5.0
    assert np.isnan(metrics.time_to_error(seconds, errors, 0.02))
    assert metrics.time_to_error(seconds, errors, 0.5) == 1.0
    assert np.isnan(metrics.time_to_error(seconds, np.array([np.nan] * 5), 0.5))


def test_loglog_slope():
    n = np.arange(1, 100, dtype=float)
    assert metrics.loglog_slope(n, 3.0 * n**-0.4) == pytest.approx(-0.4)
