"""The `beamviz` command: render, view, info, scenes, bench, compare, reference, converge.
Bad input exits 2 with one line."""

from __future__ import annotations

import argparse
import logging
import signal
import sys
import time
from dataclasses import replace
from pathlib import Path

from beamviz.errors import BeamvizInputError
from beamviz.scene import model as m
from beamviz.scene.load import MAX_BEAMS_PER_PASS, MAX_FILM_SIZE

EXIT_INPUT = 2
EXIT_NO_BACKEND = 3
MAX_PIXELS = MAX_FILM_SIZE


def _integer(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer, got {text!r}") from None


def _number(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number, got {text!r}") from None


def _positive_int(text: str) -> int:
    value = _integer(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be ≥ 1, got {value}")
    return value


def _beam_count(text: str) -> int:
    value = _positive_int(text)
    if value > MAX_BEAMS_PER_PASS:
        raise argparse.ArgumentTypeError(f"must be ≤ {MAX_BEAMS_PER_PASS}, got {text[:20]}")
    return value


def _pixels(text: str) -> int:
    value = _positive_int(text)
    if value > MAX_PIXELS:
        raise argparse.ArgumentTypeError(f"must be ≤ {MAX_PIXELS} pixels, got {value}")
    return value


def _nonneg_int(text: str) -> int:
    value = _integer(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be ≥ 0, got {value}")
    return value


def _positive_float(text: str) -> float:
    value = _number(text)
    if not value > 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text}")
    return value


def _alpha(text: str) -> float:
    value = _number(text)
    if not 0.0 < value <= 1.0:
        raise argparse.ArgumentTypeError(f"must be in (0, 1], got {text}")
    return value


def _scene(text: str) -> Path:
    """A scene argument: a file path, or the name of a bundled scene (`beamviz scenes`)."""
    from beamviz.resources import find_scene

    try:
        return find_scene(text)
    except FileNotFoundError as err:
        raise argparse.ArgumentTypeError(str(err)) from None


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # argparse's own exit code is 2 as well
        self.exit(EXIT_INPUT, f"beamviz: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    from beamviz import __version__

    parser = _Parser(prog="beamviz", description=__doc__)
    parser.add_argument("--version", action="version", version=f"beamviz {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    render = sub.add_parser("render", help="render a scene headless to EXR (and PNG)")
    render.add_argument("scene", type=_scene, help="scene file (TOML) or bundled scene name")
    render.add_argument("-o", "--output", type=Path, required=True, help="linear EXR output")
    render.add_argument("--png", type=Path, help="also write a tonemapped PNG")
    render.add_argument("--exposure", type=_number, default=0.0, help="PNG exposure in stops")
    render.add_argument("--passes", type=_positive_int)
    render.add_argument("--time-budget", type=_positive_float, metavar="SECONDS",
                        help="stop after the pass that crosses this many seconds")
    render.add_argument("--beams-per-pass", type=_beam_count, help="light paths per pass")
    render.add_argument("--width", type=_pixels)
    render.add_argument("--height", type=_pixels)
    render.add_argument("--radius", type=_positive_float, help="initial beam radius, m")
    render.add_argument("--alpha", type=_alpha, help="radius reduction α in (0, 1]")
    render.add_argument("--seed", type=_nonneg_int)
    render.add_argument("--max-bounces", type=_nonneg_int)
    render.add_argument("--kernel", choices=m.KERNELS)
    render.add_argument("--no-jitter", action="store_true",
                        help="no per-pass pixel jitter (no anti-aliasing; e.g. a reference "
                             "for compare --no-jitter)")
    render.add_argument("--backend", choices=("gpu", "cpu"), default="gpu",
                        help="gpu: OpenGL rasterization (default); cpu: the float64 reference")
    render.add_argument("--estimator", default="bb1d", metavar="NAME",
                        help="medium radiance estimator: bb1d (default) or bp2d on the GPU; "
                             "any of compare's on the CPU (docs/estimators.md)")
    render.add_argument("--checkpoint", type=Path,
                        help="save the progressive state here (atomically) as passes finish")
    render.add_argument("--checkpoint-every", type=_positive_int, default=8, metavar="N",
                        help="checkpoint after every N passes (and on stop); default 8")
    render.add_argument("--resume", type=Path, help="continue from this checkpoint")
    render.add_argument("--reference", type=Path, metavar="REF.exr",
                        help="print the error against this reference image as passes finish")
    render.add_argument("--roi", metavar="x0,y0,x1,y1|medium",
                        help="with --reference: also the error over this region")
    render.add_argument("--quiet", action="store_true", help="no progress bar")

    view = sub.add_parser("view", help="open the interactive viewer (glfw window)")
    view.add_argument("scene", type=_scene, help="scene file (TOML) or bundled scene name")
    view.add_argument("--script", type=Path, help="timed input events (JSON lines), for tests")
    view.add_argument("--save-dir", type=Path, default=Path("."),
                      help="where the S key saves EXR + PNG")
    view.add_argument("--width", type=_pixels)
    view.add_argument("--height", type=_pixels)
    view.add_argument("--beams-per-pass", type=_beam_count)
    view.add_argument("--zoom", type=_positive_int, help="window pixels per film pixel")
    view.add_argument("--max-passes", type=_positive_int)
    view.add_argument("--preview-divisor", type=_positive_int, default=2,
                      help="while the camera moves, render a film this many times smaller "
                           "each way (1: always full resolution; default 2)")

    bench = sub.add_parser("bench", help="measure shooter and GPU beam-pass throughput")
    bench.add_argument("scene", type=_scene, nargs="?",
                       help="scene file or bundled scene name (default: spotlight_fog)")
    bench.add_argument("--size", type=_pixels, default=512, help="image side in pixels")
    bench.add_argument("--paths", default="1000,10000,100000",
                       help="comma-separated light paths per pass to time")
    bench.add_argument("--dsm", action="store_true",
                       help="instead: deep shadow map resolution × passes → error and ms "
                            "(default scene: the bundled smoke_shaft)")
    bench.add_argument("--camera-paths", action="store_true",
                       help="instead: ms per pass of the specular camera paths at 320 px "
                            "wide, with the first --paths count (default scenes: disco and "
                            "ocean)")

    compare = sub.add_parser("compare", help="render a scene with several estimators and "
                                              "compare time and error")
    compare.add_argument("scene", type=_scene, help="scene file or bundled scene name")
    compare.add_argument("--estimators", default="bb1d,bp2d,pp3d",
                         help="comma-separated: pp3d, bp2d, bp3d, pb3d, pb2d, bb3d, "
                              "bb2d-query, bb2d-beam, bb1d")
    compare.add_argument("--time-budget", type=_positive_float, metavar="SECONDS",
                         help="seconds per estimator (equal time)")
    compare.add_argument("--passes", type=_positive_int, help="passes per estimator (equal "
                                                              "count)")
    compare.add_argument("--reference", type=Path, help="reference EXR (default: a long bb1d "
                                                        "render)")
    compare.add_argument("--width", type=_pixels)
    compare.add_argument("--height", type=_pixels)
    compare.add_argument("--out", type=Path, default=Path("compare"),
                         help="folder for the side-by-side PNG and the CSV")
    compare.add_argument("--backend", choices=("cpu", "gpu"), default="cpu",
                         help="cpu: every estimator, float64 (default); gpu: bb1d and bp2d "
                              "as the GPU renders them")
    compare.add_argument("--no-jitter", action="store_true",
                         help="turn the per-pass pixel jitter off (isolates the estimators at "
                              "equal time; give a reference without jitter too)")

    reference = sub.add_parser("reference", help="render a Mitsuba 3 reference of a scene "
                                                  "(the reference extra)")
    reference.add_argument("scene", type=_scene, help="scene file or bundled scene name")
    reference.add_argument("-o", "--output", type=Path, required=True, help="reference EXR")
    reference.add_argument("--spp", type=_positive_int, default=256, help="samples per pixel")
    reference.add_argument("--variant", help="Mitsuba variant (default scalar_rgb, which always "
                                             "runs; llvm_ad_rgb is faster where LLVM is installed)")

    converge = sub.add_parser("converge", help="error against a reference vs seconds, per "
                                                "setting (CSV, plot, time-to-error table)")
    converge.add_argument("scene", type=_scene, help="scene file or bundled scene name")
    converge.add_argument("--reference", type=Path, help="reference EXR (default: Mitsuba)")
    converge.add_argument("--time-budget", type=_positive_float, required=True,
                          metavar="SECONDS", help="seconds per setting")
    converge.add_argument("--vary", action="append", default=[], metavar="KEY=V1,V2",
                          help="alpha, beams_per_pass, radius, kernel, estimator, dsm_resolution, "
                               "dsm_slices, surface_radius, surface_alpha (repeatable)")
    converge.add_argument("--backend", choices=("gpu", "cpu"), default="gpu")
    converge.add_argument("--roi", metavar="x0,y0,x1,y1|medium",
                          help="also the error over this region (pixels, top-left origin, "
                               "end exclusive; medium: pixels that see no surface)")
    converge.add_argument("--out", type=Path, default=Path("converge"))

    info = sub.add_parser("info", help="print what a scene contains and what will be simulated")
    info.add_argument("scene", type=_scene, help="scene file or bundled scene name")
    sub.add_parser("scenes", help="list the bundled scenes, one line each")
    return parser


def _apply_overrides(scene: m.Scene, args: argparse.Namespace) -> m.Scene:
    film = scene.film
    if args.width is not None:
        film = replace(film, width=args.width)
    if args.height is not None:
        film = replace(film, height=args.height)
    settings = scene.render
    for key in ("passes", "beams_per_pass", "radius", "alpha", "seed", "max_bounces", "kernel"):
        value = getattr(args, key)
        if value is not None:
            settings = replace(settings, **{key: value})
    if args.no_jitter:
        settings = replace(settings, jitter=False)
    return replace(scene, film=film, render=settings)


def _check_output(path: Path, flag: str) -> None:
    if not path.parent.is_dir():
        raise BeamvizInputError(f"{flag} {path}: folder {path.parent} does not exist")
    if path.is_dir():
        raise BeamvizInputError(f"{flag} {path}: is a folder, expected a file name")


def _make_backend(name: str, prepared, estimator: str = "bb1d"):
    from beamviz.gpu.context import GpuUnavailable
    from beamviz.render import make_backend

    try:
        return make_backend(prepared, name, estimator)
    except ValueError as err:  # an estimator the backend or the scene's media cannot do
        raise BeamvizInputError(f"--estimator {estimator}: {err}") from None
    except GpuUnavailable as err:
        hint = "use --backend cpu to render without OpenGL"
        raise BackendUnavailableError(f"{err} ({hint})") from None


class BackendUnavailableError(Exception):
    """No GL context could be made for the GPU backend."""


class _StopRequest:
    """SIGINT/SIGTERM handler: the first signal lets the pass in flight finish, then the
    render stops and keeps what it has; a second SIGINT drops the pass in flight."""

    def __init__(self) -> None:
        self.signal: int | None = None
        self.passes_over = False  # once the pass loop has ended, signals are only noted

    def __call__(self, signum: int, frame) -> None:
        if self.signal is not None and signum == signal.SIGINT and not self.passes_over:
            raise KeyboardInterrupt
        self.signal = self.signal or signum

    @property
    def exit_code(self) -> int:
        return 128 + (self.signal or signal.SIGINT)


def _render(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from beamviz.accuracy.live import LiveError
    from beamviz.budget import check_memory
    from beamviz.checkpoint import Checkpoint, scene_hash
    from beamviz.render import Renderer
    from beamviz.scene.load import load_scene
    from beamviz.scene.prepare import prepare

    if args.output.suffix.lower() != ".exr":
        raise BeamvizInputError(f"-o {args.output}: the output must end in .exr")
    if args.roi is not None and args.reference is None:
        raise BeamvizInputError(f"--roi {args.roi}: needs --reference (the region's error is "
                                "measured against it)")
    _check_output(args.output, "-o")
    if args.png is not None:
        _check_output(args.png, "--png")
    if args.checkpoint is not None:
        _check_output(args.checkpoint, "--checkpoint")
    scene = _apply_overrides(load_scene(args.scene), args)
    check_memory(scene)
    # The estimator decides the pass images too (bb1d keeps the fingerprint it always had).
    fingerprint = scene_hash(scene, args.backend if args.estimator == "bb1d"
                             else f"{args.backend}/{args.estimator}")
    resume = None
    if args.resume is not None:
        resume = Checkpoint.load(args.resume)
        resume.check_matches(args.resume, fingerprint,
                             (scene.film.height, scene.film.width, 3))
    t0 = time.perf_counter()
    prepared = prepare(scene)
    prepare_s = time.perf_counter() - t0
    live = None if args.reference is None else LiveError.open(args.reference, args.roi,
                                                               prepared)
    renderer = Renderer(prepared, _make_backend(args.backend, prepared, args.estimator))
    if resume is not None:
        renderer.average.restore(resume.total, resume.passes)
        renderer.last_radius = resume.radius
    passes = scene.render.passes

    def save_checkpoint() -> None:
        if args.checkpoint is not None and renderer.average.passes:
            Checkpoint(renderer.average.sum, renderer.average.passes, renderer.last_radius,
                       fingerprint).save(args.checkpoint)

    stop = _StopRequest()
    previous = {s: signal.signal(s, stop) for s in (signal.SIGINT, signal.SIGTERM)}
    bar = tqdm(total=passes, initial=renderer.average.passes, unit="pass", disable=args.quiet,
               file=sys.stderr, desc=Path(scene.source).stem)

    def on_pass(i: int) -> bool:
        if live is not None:
            live.measure(renderer.image)
            if args.quiet:
                if i & (i - 1) == 0:  # powers of two: a log-spaced record
                    print(f"beamviz: pass {i}: {live.describe()}", file=sys.stderr)
            else:
                bar.set_postfix_str(live.describe(short=True), refresh=False)
        bar.update(1)
        if i % args.checkpoint_every == 0:
            save_checkpoint()
        return stop.signal is None

    t1 = time.perf_counter()
    try:
        renderer.run(passes, time_budget=args.time_budget, on_pass=on_pass)
    except KeyboardInterrupt:
        stop.signal = signal.SIGINT  # the pass in flight is dropped; the average is intact
    finally:
        stop.passes_over = True  # a further Ctrl-C must not break the writes below
        bar.close()
    try:
        return _finish_render(args, scene, renderer, stop, prepare_s,
                              time.perf_counter() - t1, save_checkpoint, live)
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)


def _finish_render(args, scene, renderer, stop, prepare_s, render_s,
                   save_checkpoint, live) -> int:
    """Write the outputs and print the summary of a render that has stopped."""
    from beamviz.output.exr import write_exr
    from beamviz.output.metadata import image_metadata
    from beamviz.output.png import write_png

    interrupted = stop.signal is not None
    done = renderer.average.passes
    meta = image_metadata(renderer.prepared, passes=done, backend=renderer.backend.name,
                          estimator=args.estimator, complete=not interrupted)
    if done:
        save_checkpoint()
        write_exr(args.output, renderer.image, meta)
        if args.png is not None:
            write_png(args.png, renderer.image, args.exposure)
    renderer.close()
    c = renderer.counters.values
    stages = {"prepare": prepare_s, "shoot": c["Time/shoot s"]}
    stages.update(getattr(renderer.backend, "stage_seconds", None)
                  or {renderer.backend.name: c[f"Time/{renderer.backend.name} s"]})
    print(
        f"beamviz: {done} passes, {int(c['Shooter/beams'])} beams "
        f"({int(c['Shooter/light paths'])} light paths), {renderer.backend.name} backend, "
        f"{render_s:.2f} s: " + ", ".join(f"{k} {v:.2f} s" for k, v in stages.items())
        + f"; final radius {renderer.last_radius:.3g} m"
        + (f", surface photons' {renderer.surface_radius(done):.3g} m"
           if done and renderer.plan.surface_photons.on else "")
        + (f"; wrote {args.output}" if done else "; nothing written (no pass finished)"),
        file=sys.stderr,
    )
    if live is not None and done:
        print(f"beamviz: error after {done} passes against {args.reference}: "
              f"{live.describe()}", file=sys.stderr)
    print(f"beamviz: counters: {renderer.counters.summary()}", file=sys.stderr)
    print("beamviz: simulated:\n" + "\n".join(
        f"  {line}" for line in renderer.plan.describe().splitlines()), file=sys.stderr)
    if interrupted:
        print(f"beamviz: interrupted; {args.output} holds {done} passes", file=sys.stderr)
        return stop.exit_code
    return 0


def _info(args: argparse.Namespace) -> int:
    from beamviz.plan import plan_for
    from beamviz.scene.load import load_scene
    from beamviz.scene.prepare import prepare

    prepared = prepare(load_scene(args.scene))
    print(plan_for(prepared).describe())
    return 0


def _view(args: argparse.Namespace) -> int:
    from beamviz.viewer.app import run_viewer

    return run_viewer(args.scene, width=args.width, height=args.height, script=args.script,
                      save_dir=args.save_dir, beams_per_pass=args.beams_per_pass,
                      zoom=args.zoom, max_passes=args.max_passes,
                      preview_divisor=args.preview_divisor)


def _compare(args: argparse.Namespace) -> int:
    from beamviz.compare import run_compare
    from beamviz.estimators.registry import ESTIMATORS
    from beamviz.gpu.context import GpuUnavailable
    from beamviz.output.exr import read_exr
    from beamviz.scene.load import load_scene

    names = [n.strip() for n in args.estimators.split(",") if n.strip()]
    unknown = [n for n in names if n not in ESTIMATORS]
    if unknown or not names:
        raise BeamvizInputError(f"--estimators {args.estimators}: unknown {unknown}; known: "
                                f"{', '.join(ESTIMATORS)}")
    reference = None
    if args.reference is not None:
        if not args.reference.is_file():
            raise BeamvizInputError(f"--reference {args.reference}: file not found")
        reference = read_exr(args.reference)[0].astype(float)
    scene = load_scene(args.scene)
    film = replace(scene.film, width=args.width or scene.film.width,
                   height=args.height or scene.film.height)
    args.out.mkdir(parents=True, exist_ok=True)
    try:
        table = run_compare(replace(scene, film=film), names, time_budget=args.time_budget,
                            passes=args.passes, reference=reference, out_dir=args.out,
                            jitter=False if args.no_jitter else None, backend=args.backend)
    except GpuUnavailable as err:
        raise BackendUnavailableError(f"{err} (use --backend cpu)") from None
    print(table)
    return 0


def _reference(args: argparse.Namespace) -> int:
    from beamviz.accuracy.reference import make_reference

    _check_output(args.output, "-o")
    print(make_reference(args.scene, spp=args.spp, out=args.output, variant=args.variant))
    return 0


def _converge(args: argparse.Namespace) -> int:
    from beamviz.accuracy.converge import run_converge
    from beamviz.accuracy.plots import require_matplotlib

    require_matplotlib()  # the extras it ends with, before any work
    if args.reference is None:
        from beamviz.accuracy.reference import import_mitsuba

        import_mitsuba()

    vary: dict[str, list] = {}
    for item in args.vary:
        key, sep, values = item.partition("=")
        if not sep or not values:
            raise BeamvizInputError(f"--vary {item}: expected KEY=V1,V2 (e.g. alpha=0.5,0.8)")
        vary[key.strip()] = [v.strip() for v in values.split(",") if v.strip()]
    args.out.mkdir(parents=True, exist_ok=True)
    print(run_converge(args.scene, reference=args.reference, time_budget=args.time_budget,
                       vary=vary, roi=args.roi, out_dir=args.out, backend=args.backend))
    return 0


def _bench(args: argparse.Namespace) -> int:
    from beamviz.bench import run_bench, run_camera_paths_bench, run_dsm_bench
    from beamviz.resources import data_folder
    from beamviz.scene.load import load_scene

    try:
        counts = [int(x) for x in args.paths.split(",")]
    except ValueError:
        raise BeamvizInputError(
            f"--paths {args.paths}: expected integers like 1000,10000") from None
    if not counts or min(counts) < 1:
        raise BeamvizInputError(f"--paths {args.paths}: every count must be ≥ 1")
    if args.dsm:
        path = args.scene or data_folder("scenes") / "smoke_shaft.toml"
        print(run_dsm_bench(load_scene(path), size=args.size, resolutions=[16, 32, 64, 128],
                            pass_counts=[1, 4, 16], paths=counts[0]))
        return 0
    if args.camera_paths:
        paths = [args.scene] if args.scene else [data_folder("scenes") / f"{name}.toml"
                                                 for name in ("disco", "ocean")]
        print(run_camera_paths_bench([load_scene(p) for p in paths], width=320,
                                     paths=counts[0]))
        return 0
    path = args.scene or data_folder("scenes") / "spotlight_fog.toml"
    print(run_bench(load_scene(path), size=args.size, path_counts=counts))
    return 0


def _scenes(args: argparse.Namespace) -> int:
    from beamviz.resources import bundled_scenes, scene_summary

    scenes = bundled_scenes()
    width = max(map(len, scenes), default=0)
    for name, path in scenes.items():
        print(f"{name:<{width}}  {scene_summary(path)}")
    return 0


def main(argv: list[str] | None = None) -> int:
    logging.basicConfig(level=logging.WARNING, format="beamviz: %(message)s")
    args = build_parser().parse_args(argv)
    try:
        commands = {"render": _render, "info": _info, "bench": _bench, "view": _view,
                    "compare": _compare, "reference": _reference, "converge": _converge,
                    "scenes": _scenes}
        return commands[args.command](args)
    except BeamvizInputError as err:
        print(f"beamviz: error: {err}", file=sys.stderr)
        return EXIT_INPUT
    except BackendUnavailableError as err:
        print(f"beamviz: error: {err}", file=sys.stderr)
        return EXIT_NO_BACKEND
    except OSError as err:  # an output that cannot be written (permissions, disk full)
        print(f"beamviz: error: {err.filename or ''}: {err.strerror or err}", file=sys.stderr)
        return EXIT_INPUT


if __name__ == "__main__":
    sys.exit(main())
