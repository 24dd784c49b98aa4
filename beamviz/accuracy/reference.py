"""Reference images from Mitsuba 3, each with its own noise measured, cached by scene hash.

A reference is rendered as two independent halves (different sampler seeds, equal sample
counts) and stored as three EXRs: `<name>.exr` (their mean, what a viewer shows) and
`<name>.half-a.exr`, `<name>.half-b.exr`. The halves give the per-pixel variance of the mean
(`metrics.pixel_variance_from_halves`), so every error against the reference can be reported
with the reference's own noise beside it, and corrected for it.

The cache (default ``$BEAMVIZ_REFERENCE_CACHE``, else ``$XDG_CACHE_HOME/beamviz/references``,
else ``~/.cache/beamviz/references``) is keyed by the SHA-256 of the Mitsuba description
(`MitsubaSpec.fingerprint`: camera, film, lights, media, shapes, depth, mesh triangles), the
sample count, the seed, the variant and Mitsuba's version. Beamviz's own render settings other
than `max_bounces` do not change the reference, so every α, radius or beam count of a scene
shares one.
"""

from __future__ import annotations

import os
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from beamviz.accuracy import metrics
from beamviz.accuracy.mitsuba_scene import MitsubaSpec, convert
from beamviz.errors import BeamvizInputError
from beamviz.scene.model import Scene
from beamviz.scene.prepare import PreparedScene

DEFAULT_VARIANT = "scalar_rgb"
# llvm_ad_rgb is not the default: with some LLVM builds it aborts the process while compiling
# its first kernel (seen with Mitsuba 3.9.1 here), which no try/except can catch.
BATCH_SPP = 64  # samples per pixel per mi.render call (each batch has its own seed)


class MitsubaUnavailableError(BeamvizInputError):
    """Mitsuba 3 (the `reference` extra) is not installed or the variant does not exist."""


def import_mitsuba(variant: str | None = None):
    """Import Mitsuba and set `variant` (default scalar_rgb); warnings only in its log."""
    try:
        import mitsuba as mi
    except ImportError as err:
        raise MitsubaUnavailableError(
            f"Mitsuba 3 is needed for reference images ({err}); install the reference extra: "
            "pip install 'beamviz[reference]'") from None
    variant = variant or DEFAULT_VARIANT
    if variant not in mi.variants():
        raise MitsubaUnavailableError(f"Mitsuba variant {variant!r} is not available "
                                 f"(available: {', '.join(mi.variants())})")
    mi.set_variant(variant)
    mi.set_log_level(mi.LogLevel.Warn)
    return mi


@dataclass(frozen=True)
class Reference:
    """A reference image and its two independent halves.

    half_a, half_b : (H, W, 3) float64, each from `spp // 2` samples per pixel (None when the
        reference came from a file without halves).
    image : (H, W, 3) float64, their mean.
    """

    image: np.ndarray
    half_a: np.ndarray | None
    half_b: np.ndarray | None
    spp: int
    seconds: float
    fingerprint: str
    variant: str
    notes: tuple[str, ...] = ()

    @property
    def variance(self) -> np.ndarray | None:
        """Per-pixel variance (H, W, 3) of `image`, or None without halves."""
        if self.half_a is None or self.half_b is None:
            return None
        return metrics.pixel_variance_from_halves(self.half_a, self.half_b)

    def noise_rel_rmse(self, roi: metrics.Roi = None) -> float:
        """The reference's own relative RMSE over `roi` (NaN without halves)."""
        if self.half_a is None or self.half_b is None:
            return float("nan")
        return metrics.rmse_of(metrics.noise_rel_mse(self.half_a, self.half_b, roi))

    def metadata(self) -> dict[str, str | int | float]:
        meta: dict[str, str | int | float] = {
            "reference": "mitsuba volpath", "spp": self.spp, "seconds": f"{self.seconds:.3f}",
            "fingerprint": self.fingerprint, "variant": self.variant}
        if self.half_a is not None:
            meta["noise_rel_rmse"] = f"{self.noise_rel_rmse():.6g}"
        if self.notes:
            meta["notes"] = " | ".join(self.notes)
        return meta


def render_spec(spec: MitsubaSpec, *, spp: int | None = None, time_budget: float | None = None,
                seed: int = 0, variant: str | None = None, batch_spp: int = BATCH_SPP,
                progress: Callable[[int, float], None] | None = None) -> Reference:
    """Render `spec` with Mitsuba as two independent halves.

    spp : total samples per pixel (split evenly between the halves, rounded up to whole
        batches); or
    time_budget : render batch pairs until this many seconds have passed (at least one pair).
    seed : base seed; batch k uses sampler seed `seed * 1_000_003 + k`, even k for half a,
        odd k for half b.
    progress : called as progress(spp_done, seconds) after every batch.
    """
    if (spp is None) == (time_budget is None):
        raise ValueError("give exactly one of spp and time_budget")
    mi = import_mitsuba(variant)
    batch_spp = max(1, int(batch_spp))
    if spp is not None:
        batch_spp = min(batch_spp, max(1, int(spp) // 2))
        pairs = max(1, -(-int(spp) // (2 * batch_spp)))
    sums = [None, None]
    start = time.perf_counter()
    k = 0
    with tempfile.TemporaryDirectory(prefix="beamviz-mitsuba-") as workdir:
        scene = spec.with_sampler(batch_spp).load(workdir)
        while True:
            img = np.array(mi.render(scene, spp=batch_spp, seed=seed * 1_000_003 + k),
                           dtype=np.float64)[..., :3]
            half = k % 2
            sums[half] = img if sums[half] is None else sums[half] + img
            k += 1
            elapsed = time.perf_counter() - start
            if progress is not None:
                progress(k * batch_spp, elapsed)
            if k % 2 == 0:
                if spp is not None and k // 2 >= pairs:
                    break
                if time_budget is not None and elapsed >= time_budget:
                    break
    n = k // 2
    half_a, half_b = sums[0] / n, sums[1] / n
    return Reference(0.5 * (half_a + half_b), half_a, half_b, k * batch_spp,
                     time.perf_counter() - start, spec.fingerprint(), variant or DEFAULT_VARIANT,
                     spec.notes)


def render_reference(prepared: PreparedScene, *, spp: int | None = None,
                     time_budget: float | None = None, seed: int = 0,
                     variant: str | None = None, allow_mismatch: bool = False,
                     progress: Callable[[int, float], None] | None = None) -> Reference:
    """Convert `prepared` (`mitsuba_scene.convert`) and render it (`render_spec`)."""
    spec = convert(prepared, allow_mismatch=allow_mismatch)
    return render_spec(spec, spp=spp, time_budget=time_budget, seed=seed, variant=variant,
                       progress=progress)


def default_cache_dir() -> Path:
    env = os.environ.get("BEAMVIZ_REFERENCE_CACHE")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "beamviz" / "references"


def cache_key(spec: MitsubaSpec, *, spp: int, seed: int, variant: str | None) -> str:
    import mitsuba as mi

    return spec.fingerprint(spp=int(spp), seed=int(seed), variant=variant or DEFAULT_VARIANT,
                            mitsuba=mi.__version__)


def cached_reference(prepared: PreparedScene, *, spp: int, seed: int = 0,
                     variant: str | None = None, cache_dir: Path | None = None,
                     allow_mismatch: bool = False,
                     progress: Callable[[int, float], None] | None = None) -> Reference:
    """The reference of `prepared` at `spp`, from the cache or rendered and cached."""
    import_mitsuba(variant)
    spec = convert(prepared, allow_mismatch=allow_mismatch)
    key = cache_key(spec, spp=spp, seed=seed, variant=variant)
    folder = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    path = folder / f"{key[:24]}.exr"
    if path.is_file() and half_paths(path)[0].is_file() and half_paths(path)[1].is_file():
        ref = load_reference(path)
        if ref.fingerprint == key:
            # The image depends only on the Mitsuba scene (the key); the notes are what
            # beamviz knows about the conversion today.
            return replace(ref, notes=spec.notes)
    ref = render_spec(spec, spp=spp, seed=seed, variant=variant, progress=progress)
    ref = Reference(ref.image, ref.half_a, ref.half_b, ref.spp, ref.seconds, key, ref.variant,
                    ref.notes)
    folder.mkdir(parents=True, exist_ok=True)
    save_reference(ref, path)
    return ref


def half_paths(path: Path) -> tuple[Path, Path]:
    path = Path(path)
    return (path.with_name(f"{path.stem}.half-a{path.suffix}"),
            path.with_name(f"{path.stem}.half-b{path.suffix}"))


def save_reference(ref: Reference, path: str | os.PathLike) -> Path:
    """Write the reference EXR and, when it has them, its two halves beside it."""
    from beamviz.output.exr import write_exr

    path = Path(path)
    meta = ref.metadata()
    if ref.half_a is not None and ref.half_b is not None:
        a, b = half_paths(path)
        write_exr(a, ref.half_a, {**meta, "half": "a"})
        write_exr(b, ref.half_b, {**meta, "half": "b"})
    write_exr(path, ref.image, meta)
    return path


def load_reference(path: str | os.PathLike) -> Reference:
    """Read a reference EXR (any linear RGB EXR works; its halves are used when present)."""
    from beamviz.output.exr import read_exr

    path = Path(path)
    if not path.is_file():
        raise BeamvizInputError(f"reference {path}: no such file")
    try:
        image, meta = read_exr(path)
    except Exception as err:  # OpenEXR raises several kinds for unreadable files
        raise BeamvizInputError(f"reference {path}: cannot read it as EXR ({err})") from None
    a_path, b_path = half_paths(path)
    half_a = half_b = None
    if a_path.is_file() and b_path.is_file():
        half_a = read_exr(a_path)[0].astype(np.float64)
        half_b = read_exr(b_path)[0].astype(np.float64)
        if half_a.shape != image.shape or half_b.shape != image.shape:
            half_a = half_b = None
    notes = tuple(meta["notes"].split(" | ")) if meta.get("notes") else ()
    return Reference(image.astype(np.float64), half_a, half_b, int(meta.get("spp", 0) or 0),
                     float(meta.get("seconds", 0.0) or 0.0), meta.get("fingerprint", ""),
                     meta.get("variant", ""), notes)


def make_reference(scene: str | os.PathLike | Scene, *, spp: int, out: str | os.PathLike,
                   seed: int = 0, variant: str | None = None, cache_dir: Path | None = None,
                   allow_mismatch: bool = False,
                   progress: Callable[[int, float], None] | None = None) -> Path:
    """`beamviz reference`: render (or fetch from the cache) the Mitsuba reference of a scene
    (a file, or a loaded `Scene`) at `spp` samples per pixel and write it to `out` (.exr)
    with its two halves beside it. Returns `out`."""
    from beamviz.scene.load import load_scene
    from beamviz.scene.prepare import prepare

    out = Path(out)
    if out.suffix.lower() != ".exr":
        raise BeamvizInputError(f"{out}: the reference must be written as .exr")
    if not out.parent.is_dir():
        raise BeamvizInputError(f"{out}: folder {out.parent} does not exist")
    if spp < 2:
        raise BeamvizInputError(f"spp {spp}: a reference needs at least 2 samples per pixel "
                                "(two independent halves)")
    prepared = prepare(scene if isinstance(scene, Scene) else load_scene(scene))
    ref = cached_reference(prepared, spp=spp, seed=seed, variant=variant, cache_dir=cache_dir,
                           allow_mismatch=allow_mismatch, progress=progress)
    return save_reference(ref, out)
