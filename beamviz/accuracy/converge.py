"""Error against time: run the progressive renderer against a reference and record, after
every pass, the wall time and the error (`beamviz converge`).

For each setting (the scene's own, or each value of each `vary` key, varied one key at a time
around the scene's settings) the renderer runs until `time_budget` seconds of rendering have
passed. The time counts shooting, evaluation and accumulation only: the error is measured
between passes with the clock stopped. Outputs in `out_dir`:

- `converge.csv`: one row per pass and setting (seconds, radius, rel MSE/RMSE, the same with
  the reference's noise removed, the reference's noise; `roi_` columns for the region);
- `converge_<key>.png`: rel RMSE against seconds, log-log, one curve per value, with the
  reference's noise as a dashed line;
- `final_<key>_<value>.exr`: the last image of each setting;
- `summary.md`: the Markdown summary that `run_converge` returns (reference, final errors,
  time to reach 10 %, 5 % and 2 %, the late log-log slope against passes).

Time-to-error uses the error with the reference's noise removed when the reference has halves
(`metrics.corrected_rel_mse`), since otherwise no setting could get below the reference's own
noise; both are in the CSV.
"""

from __future__ import annotations

import csv
import math
import os
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from beamviz.accuracy import metrics
from beamviz.accuracy.curves import Curve, average_curves
from beamviz.accuracy.reference import Reference, cached_reference, load_reference
from beamviz.errors import BeamvizInputError
from beamviz.scene import model as m
from beamviz.scene.prepare import PreparedScene

THRESHOLDS = (0.10, 0.05, 0.02)  # rel RMSE levels of the time-to-error table
DEFAULT_REFERENCE_SPP = 4096
MAX_PASSES = 1_000_000  # the time budget stops a run long before this

# Settings `vary` may change (max_bounces and the film would change the reference, so they
# cannot vary); their kinds and ranges are the scene format's (`scene.schema.RENDER`).
VARY_RENDER_KEYS = ("alpha", "beams_per_pass", "radius", "kernel", "beam_width",
                    "dsm_resolution", "dsm_slices", "surface_radius", "surface_alpha")
VARY_KEYS = (*VARY_RENDER_KEYS, "estimator")


def _coerce(key: str, value: Any) -> Any:
    if key == "estimator":
        from beamviz.estimators import registry

        name = str(value)
        if name not in registry.ESTIMATORS:
            raise BeamvizInputError(f"--vary estimator={name}: unknown estimator (known: "
                                    f"{', '.join(registry.ESTIMATORS)})")
        return name
    from beamviz.scene import schema
    from beamviz.scene.load import render_settings

    kind = schema.RENDER.by_name()[key].kind
    try:
        parsed = {schema.INTEGER: lambda v: int(str(v)), schema.NUMBER: float}.get(
            kind, str)(value)
    except ValueError:
        raise BeamvizInputError(f"--vary {key}={value}: expected a value of kind "
                                f"{kind}") from None
    try:
        render_settings({key: parsed})
    except BeamvizInputError as err:
        raise BeamvizInputError(f"--vary {key}={value}: out of range "
                                f"({err.problem})") from None
    return parsed


def parse_vary(vary: dict[str, list] | None) -> dict[str, list]:
    """Check and convert `vary` ({"alpha": ["0.5", "0.8"]} or numbers) key by key."""
    out: dict[str, list] = {}
    for key, values in (vary or {}).items():
        if key not in VARY_KEYS:
            raise BeamvizInputError(f"--vary {key}: cannot vary this (can vary: "
                                    f"{', '.join(VARY_KEYS)})")
        if isinstance(values, str | int | float):
            values = [values]
        if not values:
            raise BeamvizInputError(f"--vary {key}: no values given")
        out[key] = [_coerce(key, v) for v in values]
    return out


def check_estimators(prepared: PreparedScene, backend: str, estimators: list[str]) -> None:
    """Refuse, before any work, an estimator that `backend` cannot render for this scene
    (the one policy of `render.make_backend`: no silent switch to another backend)."""
    from beamviz.estimators.registry import check_supported

    for estimator in estimators:
        try:
            check_supported(estimator, prepared.media, backend)
        except ValueError as err:
            raise BeamvizInputError(f"--vary estimator={estimator}: {err}") from None


def blocked(reference: Reference, roi: metrics.Roi, block: int
            ) -> tuple[np.ndarray, np.ndarray | None, metrics.Roi]:
    """The reference image, its variance and the region as block × block means (the region:
    the blocks wholly inside it). Block means of independent pixels have 1/block² of the
    pixels' variance, so a noisy reference resolves smaller errors at a coarser scale."""
    if block <= 1:
        return reference.image, reference.variance, roi
    image = metrics.block_means(reference.image, block)
    var = reference.variance
    var = None if var is None else metrics.block_means(var, block) / (block * block)
    if roi is not None:
        roi = metrics.block_means(np.asarray(roi, float)[..., None], block)[..., 0] >= 1.0
        if not roi.any():
            raise BeamvizInputError(f"the region holds no whole {block}×{block} block")
    return image, var, roi


def measure_curve(prepared: PreparedScene, reference: Reference, *, time_budget: float,
                  backend: str = "gpu", estimator: str = "bb1d", roi: metrics.Roi = None,
                  max_passes: int | None = None, key: str = "scene", value: Any = None,
                  block: int = 1) -> tuple[Curve, np.ndarray]:
    """Render `prepared` progressively for `time_budget` seconds (or `max_passes` passes),
    measuring the error against `reference` after every pass (of block × block means when
    `block` > 1). Returns the curve and the last image."""
    from beamviz.render import Renderer, make_backend

    be = make_backend(prepared, backend, estimator)
    renderer = Renderer(prepared, be)
    curve = Curve(key, value, be.name, estimator)
    ref, variance, roi = blocked(reference, roi, block)
    noise, resolution = {}, {}
    for name, region in (("full", None), ("roi", roi)):
        if variance is not None and (name == "full" or region is not None):
            mask = np.ones(ref.shape[:2], bool) if region is None else region
            noise[name] = float(np.sum(variance[mask])) / float(np.sum(ref[mask] ** 2))
            resolution[name] = metrics.correction_resolution(ref, variance, region)
    clock = time.perf_counter
    state = {"elapsed": 0.0, "last": 0.0}
    limit = max_passes or MAX_PASSES

    def on_pass(i: int) -> bool:
        now = clock()
        state["elapsed"] += now - state["last"]
        image = renderer.image if block <= 1 else metrics.block_means(renderer.image, block)
        curve.passes.append(i)
        curve.seconds.append(state["elapsed"])
        curve.radius.append(renderer.last_radius)
        curve.full.append(metrics.error_report(image, ref, variance, None,
                                               noise=noise.get("full"),
                                               resolution=resolution.get("full")))
        if roi is not None:
            curve.roi.append(metrics.error_report(image, ref, variance, roi,
                                                  noise=noise.get("roi"),
                                                  resolution=resolution.get("roi")))
        state["last"] = clock()
        return state["elapsed"] < time_budget and i < limit

    try:
        state["last"] = clock()
        renderer.run(limit, on_pass=on_pass)
        image = renderer.image.copy()
    finally:
        renderer.close()
    return curve, image


def _settings_list(scene: m.Scene, vary: dict[str, list]) -> list[tuple[str, Any, m.Scene, str]]:
    """(key, value, scene, estimator) for every run."""
    from beamviz.scene.load import render_settings

    if not vary:
        return [("scene", None, scene, "bb1d")]
    runs = []
    for key, values in vary.items():
        for value in values:
            if key == "estimator":
                runs.append((key, value, scene, value))
            else:
                settings = render_settings({key: value}, base=scene.render,
                                           source=f"--vary {key}")
                runs.append((key, value, replace(scene, render=settings), "bb1d"))
    return runs


def _fmt_pct(x: float, floor: float = float("nan")) -> str:
    if not math.isfinite(x):
        return "—"
    if math.isfinite(floor) and x < floor:
        return f"< {100 * floor:.2f} %"
    return f"{100 * x:.2f} %"


def _fmt_s(x: float) -> str:
    return "not reached" if not math.isfinite(x) else f"{x:.2f} s"


def summarize(curves: list[Curve], reference: Reference, *, scene_name: str, time_budget: float,
              roi_given: bool, reference_roi_noise: float = float("nan"), block: int = 1
              ) -> str:
    """The Markdown summary of a converge run."""
    corrected = reference.variance is not None
    which = "with the reference's noise removed" if corrected else "against the reference"
    if block > 1:
        which = f"of {block}×{block}-pixel block means, {which}"
    lines = [f"# Convergence of `{scene_name}`", "",
             f"Reference: Mitsuba `volpath`, {reference.spp} spp, {reference.seconds:.1f} s "
             f"({reference.variant or 'from file'}); its own noise (per pixel): rel RMSE "
             f"{_fmt_pct(reference.noise_rel_rmse())} over the image"
             + (f", {_fmt_pct(reference_roi_noise)} over the region" if roi_given else "")
             + "." + (" The tables' `ref. noise` is that of the block means." if block > 1
                      else ""), ""]
    for note in reference.notes:
        lines.append(f"- Known difference: {note}")
    if reference.notes:
        lines.append("")
    runs = curves[0].runs if curves else 1
    each = (f"Each setting rendered {runs} times (seeds seed … seed + {runs - 1}) for "
            f"{time_budget:g} s, the MSEs averaged pass by pass" if runs > 1
            else f"Each setting rendered for {time_budget:g} s")
    lines.append(f"{each}. Errors are relative RMSE "
                 f"over the image, {which}; time to reach an error is the first time after "
                 "which it stays below it. With the noise removed, errors below the "
                 "reference's resolution (the uncertainty of that correction) are shown as "
                 "\"< resolution\", and levels below twice it are not timed (\"ref. too "
                 "noisy\"): render a reference with more samples to measure them.")
    lines.append("")
    regions = [("image", False)] + ([("region of interest", True)] if roi_given else [])
    for title, roi in regions:
        lines += [f"## {title.capitalize()}", "",
                  "| setting | backend | passes | seconds | final error | ref. noise | "
                  "late slope | " + " | ".join(f"t({100 * t:g} %)" for t in THRESHOLDS) + " |",
                  "|---|---|---|---|---|---|---|" + "---|" * len(THRESHOLDS)]
        for c in curves:
            e = c.errors(roi=roi, corrected=corrected)
            final = float(e[-1]) if len(e) else float("nan")
            res = c.resolution(roi=roi) if corrected else float("nan")
            reports = c.roi if roi else c.full
            ref_noise = reports[0].noise_rel_rmse if reports else float("nan")
            cells = []
            for t in THRESHOLDS:
                if math.isfinite(res) and t < 2.0 * res:
                    cells.append("ref. too noisy")
                else:
                    cells.append(_fmt_s(metrics.time_to_error(np.array(c.seconds), e, t)))
            slope = c.late_slope(roi=roi)
            lines.append(f"| {c.label} | {c.backend} | {c.passes[-1] if c.passes else 0} | "
                         f"{c.seconds[-1] if c.seconds else 0:.2f} | {_fmt_pct(final, res)} | "
                         f"{_fmt_pct(ref_noise)} | "
                         f"{'—' if not math.isfinite(slope) else f'{slope:.2f}'} | "
                         + " | ".join(cells) + " |")
        lines.append("")
    lines.append("Late slope: log-log slope of the error against passes over the last four "
                 "octaves (passes N/16 … N). Theory (docs/theory.md §3.2) for blur dimension D "
                 "(1 for bb1d): the noise falls as N^(−α/2), the bias as N^(−2(1 − α)/D) "
                 "where the radiance is smooth and N^(−(1 − α)/D) at sharp edges; so −0.4 "
                 "for bb1d at α = 0.8, and at α = 1 −0.5 while noise dominates, then 0 (a "
                 "plateau at the fixed radius's bias).")
    return "\n".join(lines) + "\n"


def write_csv(path: Path, curves: list[tuple[str, Curve]]) -> None:
    """One row per pass of each (run label, curve): "0", "1", … for single runs, "mean" for
    the average of a setting's runs."""
    fields = ["key", "value", "backend", "estimator", "run", "pass", "seconds", "radius",
              "rel_mse", "rel_rmse", "corrected_rel_mse", "corrected_rel_rmse",
              "noise_rel_rmse", "resolution_rel_rmse"]
    has_roi = any(c.roi for _, c in curves)
    if has_roi:
        fields += ["roi_rel_mse", "roi_rel_rmse", "roi_corrected_rel_mse",
                   "roi_corrected_rel_rmse", "roi_noise_rel_rmse", "roi_resolution_rel_rmse"]
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=fields)
        writer.writeheader()
        for run, c in curves:
            for k in range(len(c.passes)):
                row: dict[str, Any] = {"key": c.key, "value": c.value, "backend": c.backend,
                                       "estimator": c.estimator, "run": run,
                                       "pass": c.passes[k],
                                       "seconds": f"{c.seconds[k]:.6f}",
                                       "radius": f"{c.radius[k]:.6g}"}
                row.update({k2: f"{v:.6g}" for k2, v in c.full[k].as_dict().items()})
                if has_roi and c.roi:
                    row.update({k2: f"{v:.6g}" for k2, v in c.roi[k].as_dict("roi_").items()})
                writer.writerow(row)


def run_converge(scene: str | os.PathLike | m.Scene, *, reference: Path | None,
                 time_budget: float, vary: dict[str, list] | None, roi: Any,
                 out_dir: str | os.PathLike, backend: str = "gpu",
                 reference_spp: int = DEFAULT_REFERENCE_SPP, max_passes: int | None = None,
                 block: int = 1, repeats: int = 1, quiet: bool = True) -> str:
    """`beamviz converge`: error-vs-time curves of a scene (a file, or a loaded `Scene`; see
    the module docstring).

    reference : an EXR from `make_reference` (its halves beside it give the reference's
        noise); None renders or reuses the cached Mitsuba reference at `reference_spp`.
    time_budget : seconds of rendering per setting.
    vary : {"alpha": [0.5, 0.8], "beams_per_pass": [...], "estimator": [...], ...}; each key is
        varied on its own around the scene's settings. Every run uses `backend`; an
        estimator it cannot render for the scene is refused before any work.
    roi : None, "x0,y0,x1,y1" / (x0, y0, x1, y1) pixels (top-left origin, end exclusive),
        "medium" (pixels that see no surface) or an (H, W) bool mask.
    block : measure errors of block × block means (1: pixels). With a noisy reference (a
        light inside a medium) 4 lets it resolve errors 4× smaller, at a coarser scale.
    repeats : independent runs per setting (seeds seed, seed + 1, …), averaged into one
        expected-error curve (`average_curves`); the CSV holds every run and the mean.
    quiet : no progress bar (one step per run of a setting).
    Returns the Markdown summary (also written to out_dir/summary.md).
    """
    from beamviz.accuracy import plots
    from beamviz.accuracy.mitsuba_scene import surface_pixels
    from beamviz.output.exr import write_exr
    from beamviz.progress import progress_bar
    from beamviz.scene.load import load_scene, render_settings
    from beamviz.scene.prepare import prepare

    if not time_budget > 0:
        raise BeamvizInputError(f"time budget {time_budget}: must be > 0 seconds")
    if block < 1:
        raise BeamvizInputError(f"block {block}: must be ≥ 1 pixel")
    if repeats < 1:
        raise BeamvizInputError(f"repeats {repeats}: must be ≥ 1")
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise BeamvizInputError(f"{out}: exists and is not a folder")
    runs_vary = parse_vary(vary)
    if not isinstance(scene, m.Scene):
        scene = load_scene(scene)
    prepared = prepare(scene)
    settings = _settings_list(scene, runs_vary)
    check_estimators(prepared, backend, sorted({estimator for *_, estimator in settings}))
    shape = (scene.film.height, scene.film.width)
    try:
        mask = metrics.parse_roi(roi, shape, lambda: surface_pixels(prepared))
    except ValueError as err:
        raise BeamvizInputError(f"--roi: {err}") from None
    if reference is not None:
        ref = load_reference(reference)
        if ref.image.shape != (*shape, 3):
            raise BeamvizInputError(
                f"reference {reference}: {ref.image.shape[1]}×{ref.image.shape[0]} pixels, "
                f"the scene renders {shape[1]}×{shape[0]}")
    else:
        ref = cached_reference(prepared, spp=reference_spp)
    out.mkdir(parents=True, exist_ok=True)

    curves: list[Curve] = []
    every_run: list[tuple[int, Curve]] = []
    bar = progress_bar(len(settings) * repeats, desc=Path(scene.source).stem, unit="run",
                       quiet=quiet)
    for key, value, run_scene, estimator in settings:
        runs = []
        for r in range(repeats):
            bar.set_postfix_str(f"{key}={value}" if key != "scene" else "scene", refresh=False)
            seeded = replace(run_scene, render=render_settings(
                {"seed": run_scene.render.seed + r}, base=run_scene.render))
            curve, image = measure_curve(replace(prepared, scene=seeded), ref,
                                         time_budget=time_budget, backend=backend,
                                         estimator=estimator, roi=mask, max_passes=max_passes,
                                         key=key, value=value, block=block)
            runs.append(curve)
            every_run.append((r, curve))
            if r == 0:
                name = "scene" if key == "scene" else f"{key}_{value}"
                write_exr(out / f"final_{name}.exr", image,
                          {"scene": scene.source, "setting": curve.label,
                           "passes": curve.passes[-1], "seconds": f"{curve.seconds[-1]:.3f}"})
            bar.update(1)
        curves.append(average_curves(runs))
    bar.close()

    rows = every_run if repeats > 1 else []
    write_csv(out / "converge.csv", [*((str(r), c) for r, c in rows),
                                     *(("mean" if repeats > 1 else "0", c) for c in curves)])
    roi_noise = ref.noise_rel_rmse(mask) if mask is not None else float("nan")
    for key in dict.fromkeys(c.key for c in curves):
        group = [c for c in curves if c.key == key]
        first = group[0]
        plots.plot_convergence(
            group, out / f"converge_{key}.png",
            title=f"{Path(scene.source).stem}: {key}" + (f" ({block}×{block} blocks)"
                                                          if block > 1 else ""),
            noise=first.full[0].noise_rel_rmse if first.full else float("nan"),
            roi_noise=first.roi[0].noise_rel_rmse if first.roi else float("nan"))
    text = summarize(curves, ref, scene_name=Path(scene.source).name, time_budget=time_budget,
                     roi_given=mask is not None, reference_roi_noise=roi_noise, block=block)
    (out / "summary.md").write_text(text)
    return text
