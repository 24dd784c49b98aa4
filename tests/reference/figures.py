"""Regenerate the figures and tables of docs/accuracy.md (from the repository root):

    python -m tests.reference.figures [--out docs/accuracy] [--work /tmp/beamviz-accuracy]
                                      [--budget 30] [--reference-spp 65536]

It renders (or takes from the reference cache) Mitsuba references, runs `run_converge` on the
bundled spotlight_fog scene at 128×128 (a copy of the scene file with only [film] changed,
so the reference stays affordable on a laptop), renders the same scene with Mitsuba for the
same wall time as beamviz, measures the slope on the analytic scene, runs the grid-medium
scene smoke_shaft at 64×64 with deep shadow maps of several resolutions, compares fixed and
adaptive beam widths at equal time (spotlight_fog at 64×64 against Mitsuba, lighthouse and
underwater at 160×90 against long bb1d renders), and prints every table.
PNGs go to --out; CSVs, summaries and EXRs to --work. Not collected by pytest.
"""

from __future__ import annotations

import argparse
import re
import shutil
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from beamviz.accuracy import metrics, plots
from beamviz.accuracy.converge import blocked, run_converge
from beamviz.accuracy.mitsuba_scene import convert, surface_pixels
from beamviz.accuracy.reference import (
    cached_reference,
    half_paths,
    load_reference,
    render_spec,
    save_reference,
)
from beamviz.resources import data_folder
from beamviz.scene.load import load_scene
from beamviz.scene.prepare import prepare

BLOCK = 4  # errors of 4×4 block means: the reference's fireflies average out (docs/accuracy.md)


def scene_copy(work: Path, width: int, height: int, name: str = "spotlight_fog",
               **render: object) -> Path:
    """A bundled scene file with its film (and optionally [render] keys) changed."""
    text = (data_folder("scenes") / f"{name}.toml").read_text()
    text = re.sub(r"(?m)^width = \d+", f"width = {width}", text)
    text = re.sub(r"(?m)^height = \d+", f"height = {height}", text)
    for key, value in render.items():
        text = re.sub(rf"(?m)^{key} = .*$", f"{key} = {value}", text)
    suffix = "".join(f"_{k}{v}" for k, v in render.items())
    path = work / f"{name}_{width}x{height}{suffix}.toml"
    path.write_text(text)
    return path


def medium_below_apex(scene_path: Path, rows: int) -> np.ndarray:
    """(H, W) mask: pixels that see no surface, without the top `rows` rows. The spot's apex
    sits at the top edge; its radiance is singular there and the one jitter offset per pass
    moves that peak across pixel boundaries, so it would dominate every error (and make the
    error fall in steps as the offsets average out) whatever the setting."""
    mask = ~surface_pixels(prepare(load_scene(scene_path)))
    mask[:rows] = False
    return mask


def slope_figure(out: Path, passes: int = 256, seeds: tuple[int, ...] = (1, 2, 3)) -> None:
    """Rel RMSE against passes on the analytic scene for α = 0.8, 0.5, 1 at the scene's radius
    and α = 1 at a wide one (GPU backend): the root of the MSE averaged over `seeds` (one
    run's error curve wanders by ±0.1 in slope)."""
    from beamviz.render import Renderer
    from beamviz.render_gpu import GpuBackend
    from tests.analytic import single_scattering_reference, single_scattering_scene

    base = single_scattering_scene(0.0)
    ref, series = None, []
    n = np.arange(1, passes + 1)
    for alpha, radius in ((0.8, None), (0.5, None), (1.0, None), (1.0, 0.3)):
        mse = np.zeros(passes)
        radius = base.render.radius if radius is None else radius
        for seed in seeds:
            scene = replace(base, render=replace(base.render, alpha=alpha, seed=seed,
                                                 radius=radius, beams_per_pass=5000))
            prepared = prepare(scene)
            if ref is None:
                ref = single_scattering_reference(prepared, 0.0)
            renderer = Renderer(prepared, GpuBackend(prepared))
            errors: list[float] = []
            renderer.run(passes, on_pass=lambda i, r=renderer, e=errors, t=ref: e.append(
                metrics.rel_mse(r.image, t)))
            renderer.close()
            mse += np.array(errors) / len(seeds)
        rmse = np.sqrt(mse)
        slope = metrics.octave_slope(n, rmse, 16, passes)
        print(f"analytic scene, alpha {alpha}, r1 {radius:g} m: rel RMSE {rmse[15]:.4f} at 16 "
              f"passes, {rmse[-1]:.4f} at {passes}; slope over 16..{passes}: {slope:.3f} "
              f"(mean MSE of {len(seeds)} seeds)")
        series.append((f"α = {alpha}, r₁ = {radius:g} m (slope {slope:.2f})", n, rmse))
    plots.plot_error_vs_passes(series, out / "analytic_slope.png",
                               title="Beam×Beam 1D vs the analytic single scattering",
                               theory_slope=-0.4)


def equal_time_figure(out: Path, scene_path: Path, ref_path: Path,
                      budgets: tuple[float, ...]) -> None:
    """beamviz (GPU) and Mitsuba each given the same seconds, against the long reference."""
    from beamviz.render import Renderer
    from beamviz.render_gpu import GpuBackend

    prepared = prepare(load_scene(scene_path))
    ref = load_reference(ref_path)
    ref_b, var_b, medium_b = blocked(ref, medium_below_apex(scene_path, 8), BLOCK)
    spec = convert(prepared)
    images, titles = [ref.image], [f"reference ({ref.spp} spp, {ref.seconds / 60:.0f} min)"]
    for budget in budgets:
        renderer = Renderer(prepared, GpuBackend(prepared))
        t0 = time.perf_counter()
        renderer.run(1_000_000, time_budget=budget)
        seconds = time.perf_counter() - t0
        ours = renderer.image.copy()
        renderer.close()
        theirs = render_spec(spec, time_budget=budget, seed=101, batch_spp=4)
        for name, img, extra in (("beamviz", ours, f"{renderer.average.passes} passes"),
                                 ("Mitsuba", theirs.image, f"{theirs.spp} spp")):
            img_b = metrics.block_means(img, BLOCK)
            full = metrics.error_report(img_b, ref_b, var_b)
            roi = metrics.error_report(img_b, ref_b, var_b, medium_b)
            took = seconds if name == "beamviz" else theirs.seconds
            print(f"equal time {budget:g} s: {name} {extra} in {took:.1f} s: rel RMSE "
                  f"{100 * full.corrected_rel_rmse:.1f} % (image), "
                  f"{100 * roi.corrected_rel_rmse:.1f} % (medium below the apex), of "
                  f"{BLOCK}x{BLOCK} "
                  f"block means; reference noise {100 * full.noise_rel_rmse:.2f} % / "
                  f"{100 * roi.noise_rel_rmse:.2f} %, resolution "
                  f"{100 * roi.resolution_rel_rmse:.2f} %")
            images.append(img)
            titles.append(f"{name}, {budget:g} s ({extra})\n"
                          f"error {100 * roi.corrected_rel_rmse:.1f} % (medium, blocks)")
    plots.plot_images(images, titles, out / "equal_time.png")


def surface_agreement(scene_path: Path, ref, image_path: Path) -> None:
    """Mean radiance over each visible shape's pixels and over the medium pixels, beamviz /
    Mitsuba (surfaces get direct light and, from surface photons, indirect light)."""
    prepared = prepare(load_scene(scene_path))
    image = load_reference(image_path).image
    cam = prepared.camera
    from beamviz.tracing import walk

    dirs = cam.pixel_directions()
    w = walk(prepared, np.broadcast_to(cam.position, dirs.shape), dirs,
             np.full(len(dirs), prepared.camera_medium))
    hit = w.end_triangle.reshape(cam.height, cam.width)
    shape_of = np.where(hit >= 0, prepared.triangle_surface[np.maximum(hit, 0)], -1)
    for s, label in enumerate(prepared.surfaces.labels[: len(prepared.scene.shapes)]):
        mask = shape_of == s
        if mask.sum() == 0:
            continue
        ratio = metrics.mean_radiance(image, mask) / metrics.mean_radiance(ref.image, mask)
        print(f"surface {label} ({mask.sum()} px): beamviz/Mitsuba mean "
              f"{np.array2string(ratio, precision=3)}")
    medium = shape_of < 0
    ratio = metrics.mean_radiance(image, medium) / metrics.mean_radiance(ref.image, medium)
    print(f"medium pixels ({medium.sum()} px): beamviz/Mitsuba mean "
          f"{np.array2string(ratio, precision=4)}")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--out", type=Path, default=Path("docs/accuracy"))
    parser.add_argument("--work", type=Path, default=Path("/tmp/beamviz-accuracy"))
    parser.add_argument("--budget", type=float, default=30.0, help="seconds per setting")
    parser.add_argument("--reference-spp", type=int, default=65536)
    parser.add_argument("--smoke-spp", type=int, default=16384,
                        help="samples per pixel of the smoke_shaft reference (64×64)")
    parser.add_argument("--repeats", type=int, default=3, help="runs (seeds) per setting")
    parser.add_argument("--skip", nargs="*", default=(),
                        choices=("slope", "settings", "equal-time", "estimators", "smoke",
                                 "widths"))
    parser.add_argument("--widths-spp", type=int, default=16384,
                        help="samples per pixel of the 64×64 spotlight_fog reference")
    parser.add_argument("--widths-reference-seconds", type=float, default=120.0,
                        help="seconds of each half of the long bb1d references")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    args.work.mkdir(parents=True, exist_ok=True)

    if "slope" not in args.skip:
        slope_figure(args.out)

    if "widths" not in args.skip:
        widths_figure(args)

    scene = scene_copy(args.work, 128, 128)
    ref = cached_reference(prepare(load_scene(scene)), spp=args.reference_spp,
                           progress=lambda n, s: print(f"reference: {n} spp, {s:.0f} s",
                                                       flush=True) if n % 8192 == 0 else None)
    ref_path = args.work / "spotlight_fog_128_reference.exr"
    save_reference(ref, ref_path)
    print(f"reference: {ref.spp} spp in {ref.seconds:.0f} s, noise {ref.noise_rel_rmse():.4f}")

    if "settings" not in args.skip:
        for key, values in (("alpha", [0.5, 0.7, 0.8, 1.0]),
                            ("beams_per_pass", [2500, 10000, 40000])):
            text = run_converge(scene, reference=ref_path, time_budget=args.budget,
                                vary={key: values}, roi=medium_below_apex(scene, 8),
                                out_dir=args.work / key,
                                backend="gpu", block=BLOCK, repeats=args.repeats)
            print(text)
            (args.out / f"spotlight_fog_{key}.png").write_bytes(
                (args.work / key / f"converge_{key}.png").read_bytes())
        surface_agreement(scene, ref, args.work / "alpha" / "final_alpha_0.8.exr")

    if "equal-time" not in args.skip:
        equal_time_figure(args.out, scene, ref_path, (5.0, args.budget))

    if "estimators" not in args.skip:
        small = scene_copy(args.work, 32, 32, beams_per_pass=2000, radius=0.05)
        small_ref = cached_reference(prepare(load_scene(small)), spp=args.reference_spp)
        small_path = args.work / "spotlight_fog_32_reference.exr"
        save_reference(small_ref, small_path)
        text = run_converge(small, reference=small_path, time_budget=args.budget / 2,
                            vary={"estimator": ["bb1d", "bb2d-beam", "bb2d-query", "pb2d",
                                                "bp2d"]},
                            roi=medium_below_apex(small, 2), out_dir=args.work / "estimator",
                            backend="cpu",
                            block=2, repeats=args.repeats)
        print(text)
        (args.out / "spotlight_fog_estimators.png").write_bytes(
            (args.work / "estimator" / "converge_estimator.png").read_bytes())

    if "smoke" not in args.skip:
        smoke_figure(args)


def smoke_figure(args: argparse.Namespace) -> None:
    """The grid-medium scene: error vs time for deep shadow map resolutions (GPU)."""
    scene = scene_copy(args.work, 64, 64, "smoke_shaft")
    ref = cached_reference(prepare(load_scene(scene)), spp=args.smoke_spp)
    ref_path = args.work / "smoke_shaft_64_reference.exr"
    save_reference(ref, ref_path)
    print(f"smoke reference: {ref.spp} spp in {ref.seconds:.0f} s, noise "
          f"{ref.noise_rel_rmse():.4f}")
    text = run_converge(scene, reference=ref_path, time_budget=args.budget,
                        vary={"dsm_resolution": [8, 16, 32, 64]}, roi=None,
                        out_dir=args.work / "dsm", backend="gpu", block=BLOCK,
                        repeats=max(1, args.repeats - 1))
    print(text)
    (args.out / "smoke_shaft_dsm_resolution.png").write_bytes(
        (args.work / "dsm" / "converge_dsm_resolution.png").read_bytes())


def long_bb1d_reference(scene_path: Path, out_path: Path, seconds: float) -> None:
    """A reference for scenes Mitsuba cannot render: two independent GPU bb1d renders of
    `seconds` each (seeds +100, +101) as the halves, their mean as the image. Fixed widths
    of half the scene's radius, so its bias at the end is well below that of either run it
    judges, and it favours neither width."""
    from beamviz.output.exr import write_exr
    from beamviz.render import Renderer
    from beamviz.render_gpu import GpuBackend

    halves, passes = [], []
    for k in (100, 101):
        scene = load_scene(scene_path)
        settings = replace(scene.render, seed=scene.render.seed + k,
                           radius=scene.render.radius / 2, beam_width="fixed")
        prepared = prepare(replace(scene, render=settings))
        renderer = Renderer(prepared, GpuBackend(prepared))
        try:
            renderer.run(1_000_000, time_budget=seconds)
            halves.append(renderer.image.copy())
            passes.append(renderer.average.passes)
        finally:
            renderer.close()
    meta = {"scene": str(scene_path), "reference": "bb1d", "passes": sum(passes),
            "spp": sum(passes), "seconds": f"{2 * seconds:.0f}"}
    for path, image in zip(half_paths(out_path), halves, strict=True):
        write_exr(path, image, meta)
    write_exr(out_path, 0.5 * (halves[0] + halves[1]), meta)
    print(f"{scene_path.name}: bb1d reference of 2 × {passes} passes")


def widths_figure(args: argparse.Namespace) -> None:
    """Fixed against adaptive beam widths at equal time (GPU): spotlight_fog at 64×64 against
    Mitsuba (the whole image, the apex rows included, and the medium below them),
    lighthouse and underwater at 160×90 against long bb1d renders (Mitsuba cannot render
    their aperture lights and glass)."""
    spot = scene_copy(args.work, 64, 64)
    ref = cached_reference(prepare(load_scene(spot)), spp=args.widths_spp)
    spot_ref = args.work / "spotlight_fog_64_reference.exr"
    save_reference(ref, spot_ref)
    runs = [("spotlight_fog", spot, spot_ref, medium_below_apex(spot, 4), BLOCK)]
    # That reference resolves only a few per cent at 64×64: also against a long bb1d render,
    # with the region the apex rows.
    spot_bb1d = args.work / "spotlight_fog_64_bb1d_reference.exr"
    if not spot_bb1d.is_file():
        long_bb1d_reference(spot, spot_bb1d, args.widths_reference_seconds)
    runs.append(("spotlight_fog_bb1d", spot, spot_bb1d, "0,0,64,8", 2))
    # The copies' meshes resolve beside them, as the bundled scenes' do.
    shutil.copytree(data_folder("scenes") / "meshes", args.work / "meshes", dirs_exist_ok=True)
    for name in ("lighthouse", "underwater"):
        path = scene_copy(args.work, 160, 90, name)
        ref_path = args.work / f"{name}_160_reference.exr"
        if not ref_path.is_file():
            long_bb1d_reference(path, ref_path, args.widths_reference_seconds)
        runs.append((name, path, ref_path, None, 2))
    for name, path, ref_path, roi, block in runs:
        text = run_converge(path, reference=ref_path, time_budget=args.budget,
                            vary={"beam_width": ["fixed", "adaptive"]}, roi=roi,
                            out_dir=args.work / f"widths_{name}", backend="gpu", block=block,
                            repeats=args.repeats)
        print(f"## {name}\n{text}")
        (args.out / f"{name}_beam_width.png").write_bytes(
            (args.work / f"widths_{name}" / "converge_beam_width.png").read_bytes())


if __name__ == "__main__":
    main()
