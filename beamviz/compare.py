"""`beamviz compare`: render one scene with several estimators at equal time or equal photon
count and compare each with a reference image.

Every estimator gets its own `Renderer(prepared, CpuBackend(prepared, estimator=name))` on
the same prepared scene and seed, so pass i shoots the same light paths for all of them and
the comparison isolates the estimator. With `backend="gpu"` the estimators that the GPU
draws (bb1d and bp2d, `registry.GPU_ESTIMATORS`) run on `GpuBackend` instead, so beams
and points can be compared at equal time where they would really run. The reference is
given, or a long Beam×Beam 1D render on the same backend (REFERENCE_FACTOR × the passes, or
× the time budget, of the estimators).

Errors, over all pixels and channels, x = estimate, y = reference:
    relative RMSE = √(Σ (x - y)² / Σ y²)                  (scale-free, dominated by the
                                                            bright parts)
    relative MSE  = mean((x - y)² / (y² + ε)),  ε = (0.01·mean y)²   (every pixel counts
                                                            the same; ε keeps black pixels
                                                            finite)
Outputs: `compare.csv` (one row per estimator), `compare.png` (the reference and one tile
per estimator, labelled, tonemapped with one exposure) and `reference.exr` when the
reference was rendered here; the function returns the same table as Markdown.
"""

from __future__ import annotations

import csv
import math
import os
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

from beamviz.errors import BeamvizInputError
from beamviz.estimators import registry
from beamviz.output.atomic import write_atomically
from beamviz.output.exr import write_exr
from beamviz.output.png import tonemap
from beamviz.progress import progress_bar
from beamviz.render import Renderer, make_backend
from beamviz.scene import model as m
from beamviz.scene.load import load_scene, render_settings
from beamviz.scene.prepare import PreparedScene, prepare

REFERENCE_ESTIMATOR = "bb1d"
REFERENCE_FACTOR = 4  # a rendered reference runs this many times the most passes used
MAX_PASSES = 1_000_000  # pass cap when only a time budget is given
LABEL_HEIGHT = 14  # pixels of caption strip under each tile
MIN_TILE = 192  # films narrower than this are scaled up by a whole factor in the PNG
RELMSE_EPS = 0.01  # ε of the relative MSE, as a fraction of the reference's mean


@dataclass(frozen=True)
class CompareRow:
    """One estimator's run: what it cost and how far it is from the reference."""

    estimator: str
    dimension: int
    passes: int
    seconds: float  # wall time of the whole run (shooting + estimation)
    estimate_seconds: float  # of which the backend's pass evaluation took
    light_paths: int
    beams: int
    points: int
    final_radius: float
    rel_rmse: float
    rel_mse: float
    backend: str = "cpu"


def relative_errors(image: np.ndarray, reference: np.ndarray) -> tuple[float, float]:
    """(relative RMSE, relative MSE) of `image` against `reference` (module docstring)."""
    diff2 = (image - reference) ** 2
    ref2 = float(np.sum(reference ** 2))
    rel_rmse = math.sqrt(float(diff2.sum()) / ref2) if ref2 > 0 else math.inf
    eps = (RELMSE_EPS * float(np.mean(reference))) ** 2
    rel_mse = float(np.mean(diff2 / (reference ** 2 + eps))) if eps > 0 else math.inf
    return rel_rmse, rel_mse


def _prepare(scene: m.Scene | PreparedScene | str | os.PathLike) -> PreparedScene:
    if isinstance(scene, PreparedScene):
        return scene
    if isinstance(scene, m.Scene):
        return prepare(scene)
    return prepare(load_scene(scene))


def _render(prepared: PreparedScene, name: str, passes: int, time_budget: float | None,
            backend: str = "cpu") -> tuple[np.ndarray, Renderer, float]:
    renderer = Renderer(prepared, make_backend(prepared, backend, name))
    t0 = time.perf_counter()
    renderer.run(passes, time_budget=time_budget)
    seconds = time.perf_counter() - t0
    image = renderer.image.copy()
    renderer.close()
    return image, renderer, seconds


def run_compare(scene: m.Scene | PreparedScene | str | os.PathLike, estimators: list[str], *,
                time_budget: float | None, passes: int | None,
                reference: np.ndarray | None, out_dir: Path,
                reference_passes: int | None = None, exposure: float | None = None,
                jitter: bool | None = None, backend: str = "cpu", quiet: bool = True) -> str:
    """Render `scene` with each of `estimators` and compare them.

    Parameters
    ----------
    scene : a `Scene`, a `PreparedScene` or the path of a scene file.
    estimators : registry names (`beamviz.estimators.registry.ESTIMATORS`).
    time_budget : seconds per estimator (each stops after the pass that crosses it), or
        None. With only a time budget every estimator runs as many passes as fit (equal
        time); with only `passes` all run that many passes (equal photon count, since pass
        i shoots the same light paths for every estimator); with neither, the scene's
        `render.passes`; with both, whichever ends first.
    reference : (H, W, 3) linear reference image, or None to render one with bb1d:
        `reference_passes` passes if given, else REFERENCE_FACTOR × `passes`, or at equal
        time REFERENCE_FACTOR × `time_budget` seconds (a cheap estimator's pass count would
        make it needlessly long).
    out_dir : folder for compare.csv, compare.png (and reference.exr); created if missing.
    exposure : PNG exposure in stops; None picks one that maps the reference's 99th
        percentile to white.
    jitter : override the scene's per-pass pixel jitter (None keeps it). With jitter on,
        an estimator that runs few passes also has few anti-aliasing samples, and at equal
        time the pixel-edge and light-source noise that adds (the same for every estimator
        at the same pass count) can dominate the relative RMSE; `False` compares the
        estimators alone (then render or pass a reference without jitter too).
    backend : "cpu" (every estimator, float64) or "gpu" (bb1d and bp2d only; the rendered
        reference then comes from the GPU's bb1d as well).
    quiet : no progress bar (one step per estimator, and one for a rendered reference).

    Returns the results as a Markdown table.
    """
    unknown = [e for e in estimators if e not in registry.ESTIMATORS]
    if not estimators or unknown:
        raise BeamvizInputError(
            f"--estimators: unknown {', '.join(map(repr, unknown)) or '(none given)'}; "
            f"known: {', '.join(registry.ESTIMATORS)}")
    if time_budget is not None and time_budget < 0:
        raise BeamvizInputError(f"--time-budget {time_budget}: must be ≥ 0 seconds")
    if passes is not None and passes < 1:
        raise BeamvizInputError(f"--passes {passes}: must be ≥ 1")
    if backend not in ("cpu", "gpu"):
        raise BeamvizInputError(f"--backend {backend}: expected cpu or gpu")
    if backend == "gpu":
        cpu_only = [e for e in estimators if e not in registry.GPU_ESTIMATORS]
        if cpu_only:
            raise BeamvizInputError(
                f"--estimators: {', '.join(cpu_only)} run on the CPU only; the GPU backend "
                f"draws {', '.join(registry.GPU_ESTIMATORS)} (use --backend cpu)")
    prepared = _prepare(scene)
    if jitter is not None and jitter != prepared.settings.jitter:
        scene_j = replace(prepared.scene, render=render_settings({"jitter": jitter},
                                                                 base=prepared.settings))
        prepared = replace(prepared, scene=scene_j)
    grid = getattr(prepared.media, "heterogeneous", None)
    if grid is not None and np.any(grid) and set(estimators) - {REFERENCE_ESTIMATOR}:
        raise BeamvizInputError("compare: this scene has grid media, which only bb1d "
                                "supports")
    cam = prepared.camera
    shape = (cam.height, cam.width, 3)
    if reference is not None:
        reference = np.asarray(reference, np.float64)
        if reference.shape != shape:
            raise BeamvizInputError(f"reference image is {reference.shape[1]}×"
                                    f"{reference.shape[0]}, the scene renders "
                                    f"{cam.width}×{cam.height}")
    equal_time = passes is None and time_budget is not None
    if passes is None:
        passes = MAX_PASSES if time_budget is not None else prepared.settings.passes

    images: dict[str, np.ndarray] = {}
    rows: list[CompareRow] = []
    bar = progress_bar(len(estimators) + (reference is None), unit="render", quiet=quiet,
                       desc=Path(prepared.scene.source).stem)
    for name in estimators:
        bar.set_postfix_str(name)
        image, renderer, seconds = _render(prepared, name, passes, time_budget, backend)
        bar.update(1)
        images[name] = image
        c = renderer.counters.values
        rows.append(CompareRow(
            name, renderer.backend.blur_dimension, renderer.average.passes, seconds,
            float(c.get(f"Time/{renderer.backend.name} s", 0.0)),
            int(c.get("Shooter/light paths", 0)),
            int(c.get("Shooter/beams", 0)),
            int(c.get("Shooter/volume photons", 0)), renderer.last_radius, math.nan,
            math.nan, backend))

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    if reference is None:
        if reference_passes is not None:
            ref_passes, ref_budget = reference_passes, None
        elif equal_time:  # REFERENCE_FACTOR × the budget: a cheap estimator's pass count
            ref_passes, ref_budget = MAX_PASSES, REFERENCE_FACTOR * time_budget
        else:
            ref_passes, ref_budget = REFERENCE_FACTOR * passes, None
        bar.set_postfix_str(f"reference ({REFERENCE_ESTIMATOR})")
        reference, ref_run, ref_seconds = _render(prepared, REFERENCE_ESTIMATOR, ref_passes,
                                                  ref_budget, backend)
        bar.update(1)
        ref_passes = ref_run.average.passes
        write_exr(out_dir / "reference.exr", reference,
                  {"estimator": REFERENCE_ESTIMATOR, "passes": ref_passes,
                   "seconds": f"{ref_seconds:.2f}", "backend": backend})
        ref_label = f"reference: {REFERENCE_ESTIMATOR} ({backend}), {ref_passes} passes"
    else:
        ref_label = "reference (given)"
    bar.close()
    rows = [_with_errors(r, images[r.estimator], reference) for r in rows]

    _write_csv(out_dir / "compare.csv", rows)
    _write_png(out_dir / "compare.png", reference, ref_label, images, rows, exposure)
    return markdown_table(rows)


def _with_errors(row: CompareRow, image: np.ndarray, reference: np.ndarray) -> CompareRow:
    rel_rmse, rel_mse = relative_errors(image, reference)
    return CompareRow(**{**row.__dict__, "rel_rmse": rel_rmse, "rel_mse": rel_mse})


_COLUMNS = ("estimator", "backend", "dimension", "passes", "seconds", "estimate_seconds",
            "light_paths", "beams", "points", "final_radius", "rel_rmse", "rel_mse")


def _write_csv(path: Path, rows: list[CompareRow]) -> None:
    def write(temp: str) -> None:
        with open(temp, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(_COLUMNS)
            for r in rows:
                w.writerow([getattr(r, c) if not isinstance(getattr(r, c), float)
                            else f"{getattr(r, c):.6g}" for c in _COLUMNS])
    write_atomically(path, write)


def markdown_table(rows: list[CompareRow]) -> str:
    """The rows as a GitHub Markdown table."""
    head = ("| estimator | blur D | passes | time s | light paths | beams | points "
            "| rel. RMSE | rel. MSE |")
    lines = [head, "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r.estimator} | {r.dimension} | {r.passes} | {r.seconds:.2f} "
                     f"| {r.light_paths} | {r.beams} | {r.points} | {r.rel_rmse:.4f} "
                     f"| {r.rel_mse:.4g} |")
    return "\n".join(lines)


def _auto_exposure(reference: np.ndarray) -> float:
    """Stops that map the reference's 99th percentile to 1."""
    top = float(np.percentile(reference, 99))
    return -math.log2(top) if top > 0 else 0.0


def _write_png(path: Path, reference: np.ndarray, ref_label: str,
               images: dict[str, np.ndarray], rows: list[CompareRow],
               exposure: float | None) -> None:
    """Reference, then each estimator, side by side, each captioned."""
    exposure = _auto_exposure(reference) if exposure is None else exposure
    h, w = reference.shape[:2]
    scale = max(1, math.ceil(MIN_TILE / w))  # tiny films are blown up (nearest neighbour)
    tw, th = w * scale, h * scale
    tiles = [(ref_label, reference)]
    tiles += [(f"{r.estimator} {r.passes}p RMSE {r.rel_rmse:.3f}", images[r.estimator])
              for r in rows]
    sheet = Image.new("RGB", (tw * len(tiles), th + LABEL_HEIGHT), (0, 0, 0))
    draw = ImageDraw.Draw(sheet)
    for k, (label, image) in enumerate(tiles):
        tile = Image.fromarray(tonemap(image, exposure), mode="RGB")
        if scale > 1:
            tile = tile.resize((tw, th), Image.Resampling.NEAREST)
        sheet.paste(tile, (k * tw, 0))
        draw.text((k * tw + 2, th + 1), label[: max(1, tw // 6)], fill=(255, 255, 255))
    write_atomically(path, lambda temp: sheet.save(temp, format="PNG"))
