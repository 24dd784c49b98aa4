"""Error metrics between a rendered image and a reference, and the reference's own noise.

All images are (H, W, 3) linear radiance. A region of interest is an (H, W) bool mask (or
None for the whole image); `parse_roi` turns the command line's forms into one.

Relative errors are normalised by the reference's energy over the region, not per pixel:

    rel_mse  = Σ (x − r)² / Σ r²          rel_rmse = √rel_mse

so black pixels (outside a spot's cone, empty background) neither divide by zero nor dominate.
A reference made by Monte Carlo has noise of its own. With two independent halves a, b of
equal sample count and reference r = (a + b)/2, the per-pixel variance of r is estimated
without bias by ((a − b)/2)², so

    E[Σ (x − r)²] = Σ (x − truth)² + Σ Var(r)

and `corrected_rel_mse` subtracts the second term: the error of x against the truth, which is
what a time-to-error figure should measure. Always report the reference noise beside it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

Roi = np.ndarray | None  # (H, W) bool mask, or None for every pixel


def _mask(shape: tuple[int, ...], roi: Roi) -> np.ndarray:
    if roi is None:
        return np.ones(shape[:2], bool)
    roi = np.asarray(roi, bool)
    if roi.shape != tuple(shape[:2]):
        raise ValueError(f"region of interest of shape {roi.shape}, image is {shape[:2]}")
    return roi


def _energy(reference: np.ndarray, mask: np.ndarray) -> float:
    energy = float(np.sum(np.square(reference[mask], dtype=np.float64)))
    if not energy > 0:
        raise ValueError("the reference is black over the region; relative errors are "
                         "undefined there")
    return energy


def rel_mse(image: np.ndarray, reference: np.ndarray, roi: Roi = None) -> float:
    """Σ (x − r)² / Σ r² over the region's pixels and channels."""
    mask = _mask(reference.shape, roi)
    diff = np.asarray(image, np.float64)[mask] - np.asarray(reference, np.float64)[mask]
    return float(np.sum(diff * diff)) / _energy(np.asarray(reference, np.float64), mask)


def rel_rmse(image: np.ndarray, reference: np.ndarray, roi: Roi = None) -> float:
    return float(np.sqrt(rel_mse(image, reference, roi)))


def pixel_variance_from_halves(half_a: np.ndarray, half_b: np.ndarray) -> np.ndarray:
    """Unbiased per-pixel variance (H, W, 3) of the mean of two independent, equally sampled
    estimates: E[((a − b)/2)²] = (Var a + Var b)/4 = Var((a + b)/2)."""
    d = 0.5 * (np.asarray(half_a, np.float64) - np.asarray(half_b, np.float64))
    return d * d


def noise_rel_mse(half_a: np.ndarray, half_b: np.ndarray, roi: Roi = None) -> float:
    """The reference's own relative MSE (against the truth, in expectation), from its halves."""
    ref = 0.5 * (np.asarray(half_a, np.float64) + np.asarray(half_b, np.float64))
    mask = _mask(ref.shape, roi)
    return float(np.sum(pixel_variance_from_halves(half_a, half_b)[mask])) / _energy(ref, mask)


def corrected_rel_mse(image: np.ndarray, reference: np.ndarray, variance: np.ndarray,
                      roi: Roi = None) -> float:
    """rel_mse with the reference's noise removed: (Σ (x − r)² − Σ Var r) / Σ r².

    variance : (H, W, 3) per-pixel variance of the reference (`pixel_variance_from_halves`).
    May come out slightly negative when x is closer to the truth than the reference's noise
    can resolve; `rmse_of` clips it at 0.
    """
    mask = _mask(reference.shape, roi)
    ref = np.asarray(reference, np.float64)
    diff = np.asarray(image, np.float64)[mask] - ref[mask]
    return (float(np.sum(diff * diff)) - float(np.sum(variance[mask]))) / _energy(ref, mask)


def correction_resolution(reference: np.ndarray, variance: np.ndarray, roi: Roi = None) -> float:
    """One standard deviation, in rel-MSE units, of `corrected_rel_mse`'s correction.

    Each per-pixel variance estimate ((a − b)/2)² is Var·χ²₁/… with standard deviation
    √2·Var, and the reference's squared noise inside the raw error fluctuates as much again,
    so the corrected MSE is uncertain by about 2·√(Σ v²)/Σ r². Corrected errors below this
    cannot be told from zero: report them as "below the reference's resolution".
    """
    mask = _mask(reference.shape, roi)
    v = np.asarray(variance, np.float64)[mask]
    return 2.0 * float(np.sqrt(np.sum(v * v))) / _energy(np.asarray(reference, np.float64), mask)


def rmse_of(mse: float) -> float:
    return float(np.sqrt(max(mse, 0.0)))


def block_means(image: np.ndarray, block: int) -> np.ndarray:
    """Means over block × block tiles (H // block, W // block, 3); a remainder is cropped."""
    h, w = image.shape[0] // block * block, image.shape[1] // block * block
    if h == 0 or w == 0:
        raise ValueError(f"block {block} is larger than the image {image.shape[:2]}")
    x = np.asarray(image, np.float64)[:h, :w]
    return x.reshape(h // block, block, w // block, block, -1).mean(axis=(1, 3))


def block_rel_rmse(image: np.ndarray, reference: np.ndarray, block: int,
                   variance: np.ndarray | None = None) -> float:
    """Relative RMSE of block means; with the reference's per-pixel `variance` the noise of
    its block means (mean variance / block²: independent pixels) is subtracted."""
    xb, rb = block_means(image, block), block_means(reference, block)
    if variance is None:
        return rel_rmse(xb, rb)
    vb = block_means(variance, block) / (block * block)
    return rmse_of(corrected_rel_mse(xb, rb, vb))


def trimmed_rel_mse(image: np.ndarray, reference: np.ndarray, trim: float = 0.01,
                    roi: Roi = None) -> float:
    """rel_mse without the `trim` fraction of pixels with the largest squared error (summed
    over channels): robust to the reference's rare fireflies (a light inside a medium)."""
    if not 0.0 <= trim < 1.0:
        raise ValueError(f"trim must be in [0, 1), got {trim}")
    mask = _mask(reference.shape, roi)
    ref = np.asarray(reference, np.float64)[mask]
    err = np.sum((np.asarray(image, np.float64)[mask] - ref) ** 2, axis=-1)
    keep = np.argsort(err)[: max(1, int(np.ceil(len(err) * (1.0 - trim))))]
    energy = float(np.sum(ref[keep] ** 2))
    if not energy > 0:
        raise ValueError("the reference is black over the kept pixels")
    return float(np.sum(err[keep])) / energy


def mean_radiance(image: np.ndarray, roi: Roi = None) -> np.ndarray:
    """Mean radiance (3,) per channel over the region."""
    mask = _mask(image.shape, roi)
    return np.asarray(image, np.float64)[mask].mean(axis=0)


def mean_standard_error(variance: np.ndarray, roi: Roi = None) -> np.ndarray:
    """Standard error (3,) of the region's mean radiance for an image whose pixels are
    independent with per-pixel `variance` (H, W, 3) (a path tracer with a box filter)."""
    mask = _mask(variance.shape, roi)
    n = int(mask.sum())
    return np.sqrt(np.sum(variance[mask], axis=0)) / n


@dataclass(frozen=True)
class ErrorReport:
    """Errors of one image against a reference (fractions, not percent).

    rel_mse, rel_rmse : against the reference as it is.
    corrected_rel_mse, corrected_rel_rmse : with the reference's noise removed (NaN if the
        reference has no halves).
    noise_rel_rmse : the reference's own noise over the same region (NaN if unknown).
    resolution_rel_rmse : the smallest corrected rel RMSE that can be told from zero, √ of
        `correction_resolution` (NaN if unknown).
    """

    rel_mse: float
    rel_rmse: float
    corrected_rel_mse: float
    corrected_rel_rmse: float
    noise_rel_rmse: float
    resolution_rel_rmse: float

    def as_dict(self, prefix: str = "") -> dict[str, float]:
        return {f"{prefix}{k}": v for k, v in self.__dict__.items()}


def error_report(image: np.ndarray, reference: np.ndarray, variance: np.ndarray | None = None,
                 roi: Roi = None, *, noise: float | None = None,
                 resolution: float | None = None) -> ErrorReport:
    """All errors of `image` against `reference` over `roi` (see `ErrorReport`).

    noise, resolution : the reference's noise rel MSE and `correction_resolution` over this
        region, if already computed (they do not depend on `image`).
    """
    mse = rel_mse(image, reference, roi)
    if variance is None:
        nan = float("nan")
        return ErrorReport(mse, rmse_of(mse), nan, nan, nan, nan)
    if noise is None:
        mask = _mask(reference.shape, roi)
        noise = float(np.sum(variance[mask])) / _energy(np.asarray(reference, np.float64), mask)
    if resolution is None:
        resolution = correction_resolution(reference, variance, roi)
    corrected = mse - noise
    return ErrorReport(mse, rmse_of(mse), corrected, rmse_of(corrected), rmse_of(noise),
                       rmse_of(resolution))


def live_error(reference: np.ndarray, variance: np.ndarray | None = None,
               roi: Roi = None) -> Callable[[np.ndarray], dict[str, float]]:
    """A hook for `render --reference`: returns f(image) -> {"rel_mse", "rel_rmse", ...}.

    The reference's energy and noise are computed once, so each call costs one pass over the
    image. With a region, the keys of the region's errors are prefixed "roi_".
    """
    ref = np.asarray(reference, np.float64)
    if ref.ndim != 3 or ref.shape[2] != 3:
        raise ValueError(f"reference must be (H, W, 3), got {ref.shape}")
    regions: list[tuple[str, np.ndarray]] = [("", _mask(ref.shape, None))]
    if roi is not None:
        regions.append(("roi_", _mask(ref.shape, roi)))
    prepared = []
    for prefix, mask in regions:
        energy = _energy(ref, mask)
        noise = None if variance is None else float(np.sum(variance[mask])) / energy
        prepared.append((prefix, mask, energy, noise))

    def measure(image: np.ndarray) -> dict[str, float]:
        if image.shape != ref.shape:
            raise ValueError(f"image of shape {image.shape}, reference is {ref.shape}")
        out: dict[str, float] = {}
        for prefix, mask, energy, noise in prepared:
            diff = np.asarray(image, np.float64)[mask] - ref[mask]
            mse = float(np.sum(diff * diff)) / energy
            out[f"{prefix}rel_mse"] = mse
            out[f"{prefix}rel_rmse"] = rmse_of(mse)
            if noise is not None:
                out[f"{prefix}corrected_rel_rmse"] = rmse_of(mse - noise)
                out[f"{prefix}noise_rel_rmse"] = rmse_of(noise)
        return out

    return measure


def parse_roi(roi: str | tuple[int, int, int, int] | np.ndarray | None, shape: tuple[int, int],
              surface_pixels: Callable[[], np.ndarray] | None = None) -> Roi:
    """A region of interest as an (H, W) mask.

    roi : None (whole image); an (H, W) bool array; a box (x0, y0, x1, y1) in pixels, x to the
        right and y down from the top-left corner, end exclusive (a string "x0,y0,x1,y1" too);
        or "medium": the pixels whose camera ray ends on no visible surface (needs
        `surface_pixels`, a function returning the (H, W) mask of surface pixels).
    shape : (H, W) of the image.
    """
    if roi is None:
        return None
    if isinstance(roi, np.ndarray):
        return _mask(tuple(shape), roi)
    if isinstance(roi, str):
        text = roi.strip().lower()
        if text == "medium":
            if surface_pixels is None:
                raise ValueError("roi 'medium' needs the scene (which pixels see a surface)")
            mask = ~np.asarray(surface_pixels(), bool)
            if not mask.any():
                raise ValueError("roi 'medium': every pixel sees a surface")
            return mask
        try:
            roi = tuple(int(v) for v in text.split(","))  # type: ignore[assignment]
        except ValueError:
            raise ValueError(f"roi {roi!r}: expected 'x0,y0,x1,y1' or 'medium'") from None
    box = tuple(int(v) for v in roi)  # type: ignore[union-attr]
    if len(box) != 4:
        raise ValueError(f"roi {roi!r}: expected four numbers x0,y0,x1,y1")
    x0, y0, x1, y1 = box
    h, w = shape
    if not (0 <= x0 < x1 <= w and 0 <= y0 < y1 <= h):
        raise ValueError(f"roi {box}: must satisfy 0 ≤ x0 < x1 ≤ {w} and 0 ≤ y0 < y1 ≤ {h}")
    mask = np.zeros((h, w), bool)
    mask[y0:y1, x0:x1] = True
    return mask


def time_to_error(seconds: np.ndarray, errors: np.ndarray, threshold: float) -> float:
    """First time after which the error stays at or below `threshold` for the rest of the run
    (NaN if it never does). `errors` is rel RMSE after each pass, at `seconds`."""
    seconds, errors = np.asarray(seconds, float), np.asarray(errors, float)
    if len(errors) == 0:
        return float("nan")
    above = np.flatnonzero(~(errors <= threshold))
    if len(above) == 0:
        return float(seconds[0])
    last = above[-1]
    return float(seconds[last + 1]) if last + 1 < len(seconds) else float("nan")


def loglog_slope(x: np.ndarray, y: np.ndarray) -> float:
    """Least-squares slope of log y against log x (every point weighs the same)."""
    lx, ly = np.log(np.asarray(x, float)), np.log(np.asarray(y, float))
    return float(np.polyfit(lx, ly, 1)[0])


def octave_slope(passes: np.ndarray, errors: np.ndarray, first: int, last: int,
                 points: int = 24) -> float:
    """Log-log slope of `errors` against `passes` between passes `first` and `last`, fitted
    on (about) `points` passes spaced evenly in log: every octave weighs the same, where a fit
    on every pass would be decided by the last octave alone (it holds half the passes)."""
    passes, errors = np.asarray(passes), np.asarray(errors, float)
    wanted = np.unique(np.round(np.geomspace(first, last, points)).astype(int))
    idx = np.searchsorted(passes, wanted)
    idx = np.unique(idx[(idx < len(passes))])
    idx = idx[(passes[idx] >= first) & (passes[idx] <= last) & (errors[idx] > 0)]
    if len(idx) < 3:
        return float("nan")
    return loglog_slope(passes[idx], errors[idx])
