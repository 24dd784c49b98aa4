"""The `beamviz` command: render, view, info, scenes, bench, compare, reference, converge,
schema, import.
Bad input exits 2 with one line."""

from __future__ import annotations

import argparse
import logging
import signal
import sys
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

from beamviz.errors import BeamvizInputError, SceneError
from beamviz.scene import model as m
from beamviz.scene.load import MAX_FILM_SIZE

EXIT_INPUT = 2
EXIT_NO_BACKEND = 3
MAX_PIXELS = MAX_FILM_SIZE
BENCH_SIZE = 512  # default bench film side, pixels
CAMERA_PATHS_BENCH_WIDTH = 320  # pixels across of `bench --camera-paths` (its film's aspect kept)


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


def _setting(name: str) -> Callable[[str], Any]:
    """The argparse type of a flag that sets the [render] key `name`: the text read as the
    key's kind, then checked by the scene loader (`render_settings`), so a flag and a scene
    file accept exactly the same values."""
    from beamviz.scene import schema
    from beamviz.scene.load import render_settings

    kind = schema.RENDER.by_name()[name].kind
    read = {schema.INTEGER: _integer, schema.NUMBER: _number}.get(kind, str)

    def parse(text: str) -> Any:
        value = read(text)
        try:
            render_settings({name: value})
        except SceneError as err:
            raise argparse.ArgumentTypeError(err.problem) from None
        return value

    parse.__name__ = name  # argparse names the type in its "invalid value" message
    return parse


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


def _hidden_alias(parser: argparse.ArgumentParser, flag: str, dest: str, **kwargs) -> None:
    """An old spelling kept working for one release, without showing in --help."""
    parser.add_argument(flag, dest=dest, help=argparse.SUPPRESS, default=argparse.SUPPRESS,
                        **kwargs)


def _add_film_flags(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--width", type=_pixels, help="film width in pixels (default: the "
                                                      "scene's)")
    parser.add_argument("--height", type=_pixels, help="film height in pixels")


def _add_sampling_flags(parser: argparse.ArgumentParser, *, passes_help: str,
                        beams: bool = True) -> None:
    if beams:
        parser.add_argument("--beams-per-pass", type=_setting("beams_per_pass"),
                            help="light paths per pass")
    parser.add_argument("--passes", type=_setting("passes"), help=passes_help)
    parser.add_argument("--seed", type=_setting("seed"), help="base seed (default: the scene's)")


def _add_backend_flag(parser: argparse.ArgumentParser, default: str | None = "gpu") -> None:
    parser.add_argument("--backend", choices=("gpu", "cpu"), default=default,
                        help="gpu: OpenGL rasterization (default); cpu: the float64 reference")


def _add_quiet_flag(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--quiet", action="store_true",
                        help="no progress bar, only the summary")


LOCAL_ONLY = "runs on this machine only"


def build_parser() -> argparse.ArgumentParser:
    from beamviz import __version__

    parser = _Parser(prog="beamviz", description=__doc__)
    parser.add_argument("--version", action="version", version=f"beamviz {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser,
                                metavar="COMMAND")

    render = sub.add_parser("render", help="render a scene headless to EXR (and PNG)")
    render.add_argument("scene", type=_scene, nargs="?",
                        help="scene file (TOML) or bundled scene name")
    render.add_argument("--from", dest="source_image", type=Path, metavar="IMAGE",
                        help="re-render the image an EXR (or a viewer's JSON) records: its "
                             "scene file, camera, film, settings, backend and passes")
    render.add_argument("-o", "--output", type=Path, required=True, help="linear EXR output")
    render.add_argument("--png", type=Path, help="also write a tonemapped PNG")
    render.add_argument("--exposure", type=_number, default=0.0, help="PNG exposure in stops")
    _add_sampling_flags(render, passes_help="passes to render (default: the scene's)")
    render.add_argument("--time-budget", type=_positive_float, metavar="SECONDS",
                        help="stop after the pass that crosses this many seconds")
    _add_film_flags(render)
    render.add_argument("--radius", type=_setting("radius"), help="initial beam radius, m")
    render.add_argument("--alpha", type=_setting("alpha"), help="radius reduction α in (0, 1]")
    render.add_argument("--max-bounces", type=_setting("max_bounces"))
    render.add_argument("--kernel", choices=m.KERNELS)
    render.add_argument("--beam-width", choices=m.BEAM_WIDTHS,
                        help="fixed: every beam the radius r_1 at pass 1; adaptive: each its "
                             "own from its photon differential (bb1d only)")
    render.add_argument("--no-jitter", action="store_true",
                        help="no per-pass pixel jitter (no anti-aliasing; e.g. a reference "
                             "for compare --no-jitter)")
    # None: gpu, or with --from the backend the image was made with.
    _add_backend_flag(render, default=None)
    render.add_argument("--estimator", metavar="NAME",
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
    _add_quiet_flag(render)
    render.add_argument("--workers", type=_positive_int, metavar="N",
                        help="spread the passes over N Ray workers: a local Ray cluster, or "
                             "with --cluster N workers on it (the cluster extra; "
                             "docs/cluster.md)")
    render.add_argument("--cluster", metavar="ADDRESS",
                        help="spread the passes over the workers of a running Ray cluster: "
                             "auto, ray://host:10001, ... (default: one worker per GPU, or "
                             "per node)")

    view = sub.add_parser("view", help=f"open the interactive viewer (glfw window; "
                                       f"{LOCAL_ONLY})")
    view.add_argument("scene", type=_scene, help="scene file (TOML) or bundled scene name")
    view.add_argument("--script", type=Path, help="timed input events (JSON lines), for tests")
    view.add_argument("--out-dir", type=Path, default=Path("."),
                      help="where the S and P keys save, and a script's files go "
                           "(default: here)")
    _hidden_alias(view, "--save-dir", "out_dir", type=Path)
    _add_film_flags(view)
    _add_sampling_flags(view, passes_help="stop refining after this many passes")
    _hidden_alias(view, "--max-passes", "passes", type=_setting("passes"))
    view.add_argument("--zoom", type=_positive_int, help="window pixels per film pixel")
    view.add_argument("--preview-divisor", type=_positive_int, default=2,
                      help="while the camera moves, render a film this many times smaller "
                           "each way (1: always full resolution; default 2)")
    view.add_argument("--hidden", action="store_true",
                      help="never show the window (scripted runs: input, scripts and saving "
                           "work the same)")

    bench = sub.add_parser("bench", help="measure shooter and GPU beam-pass throughput")
    bench.add_argument("scene", type=_scene, nargs="?",
                       help="scene file or bundled scene name (default: spotlight_fog)")
    bench.add_argument("--width", type=_pixels, default=BENCH_SIZE,
                       help=f"film width in pixels (default {BENCH_SIZE})")
    bench.add_argument("--height", type=_pixels, default=BENCH_SIZE,
                       help=f"film height in pixels (default {BENCH_SIZE})")
    _hidden_alias(bench, "--size", "size", type=_pixels)
    bench.add_argument("--beams-per-pass", default="1000,10000,100000", metavar="N[,N...]",
                       help="comma-separated light paths per pass to time")
    _hidden_alias(bench, "--paths", "beams_per_pass")
    bench.add_argument("--seed", type=_setting("seed"), help="base seed (default: the scene's)")
    bench.add_argument("--dsm", action="store_true",
                       help="instead: deep shadow map resolution × passes → error and ms "
                            "(default scene: the bundled smoke_shaft)")
    bench.add_argument("--camera-paths", action="store_true",
                       help="instead: ms per pass of the specular camera paths at 320 px "
                            "wide, with the first --beams-per-pass count (default scenes: "
                            "disco and ocean)")
    _add_quiet_flag(bench)

    compare = sub.add_parser("compare", help="render a scene with several estimators and "
                                              "compare time and error")
    compare.add_argument("scene", type=_scene, help="scene file or bundled scene name")
    compare.add_argument("--estimators",
                         help="comma-separated: pp3d, bp2d, bp3d, pb3d, pb2d, bb3d, "
                              "bb2d-query, bb2d-beam, bb1d (default: bb1d,bp2d on the GPU, "
                              "bb1d,bp2d,pp3d on the CPU)")
    compare.add_argument("--time-budget", type=_positive_float, metavar="SECONDS",
                         help="seconds per estimator (equal time)")
    _add_sampling_flags(compare, passes_help="passes per estimator (equal count)")
    compare.add_argument("--reference", type=Path, help="reference EXR (default: a long bb1d "
                                                        "render)")
    _add_film_flags(compare)
    compare.add_argument("--out-dir", type=Path, default=Path("compare"),
                         help="folder for the side-by-side PNG and the CSV")
    _hidden_alias(compare, "--out", "out_dir", type=Path)
    _add_backend_flag(compare)
    compare.add_argument("--no-jitter", action="store_true",
                         help="turn the per-pass pixel jitter off (isolates the estimators at "
                              "equal time; give a reference without jitter too)")
    _add_quiet_flag(compare)

    reference = sub.add_parser("reference", help=f"render a Mitsuba 3 reference of a scene "
                                                  f"(the reference extra; {LOCAL_ONLY})")
    reference.add_argument("scene", type=_scene, help="scene file or bundled scene name")
    reference.add_argument("-o", "--output", type=Path, required=True, help="reference EXR")
    _add_film_flags(reference)
    reference.add_argument("--spp", type=_positive_int, default=256, help="samples per pixel")
    reference.add_argument("--seed", type=_nonneg_int, default=0, help="Mitsuba's seed")
    reference.add_argument("--variant", help="Mitsuba variant (default scalar_rgb, which always "
                                             "runs; llvm_ad_rgb is faster where LLVM is installed)")
    _add_quiet_flag(reference)

    converge = sub.add_parser("converge", help=f"error against a reference vs seconds, per "
                                                f"setting (CSV, plot, time-to-error table; "
                                                f"{LOCAL_ONLY})")
    converge.add_argument("scene", type=_scene, help="scene file or bundled scene name")
    converge.add_argument("--reference", type=Path, help="reference EXR (default: Mitsuba)")
    converge.add_argument("--time-budget", type=_positive_float, required=True,
                          metavar="SECONDS", help="seconds per setting")
    converge.add_argument("--vary", action="append", default=[], metavar="KEY=V1,V2",
                          help="alpha, beams_per_pass, radius, kernel, beam_width, estimator, "
                               "dsm_resolution, dsm_slices, surface_radius, surface_alpha "
                               "(repeatable)")
    _add_film_flags(converge)
    _add_sampling_flags(converge, passes_help="at most this many passes per setting")
    _add_backend_flag(converge)
    converge.add_argument("--roi", metavar="x0,y0,x1,y1|medium",
                          help="also the error over this region (pixels, top-left origin, "
                               "end exclusive; medium: pixels that see no surface)")
    converge.add_argument("--out-dir", type=Path, default=Path("converge"),
                          help="folder for the CSV, the plots and the summary")
    _hidden_alias(converge, "--out", "out_dir", type=Path)
    _add_quiet_flag(converge)

    info = sub.add_parser("info", help="print what a scene contains and what will be simulated")
    info.add_argument("scene", type=_scene, help="scene file or bundled scene name")
    sub.add_parser("scenes", help="list the bundled scenes, one line each")
    schema = sub.add_parser("schema", help="print the JSON Schema of scene files (for editors)")
    schema.add_argument("-o", "--output", type=Path, help="write it to this file instead")
    imp = sub.add_parser("import", help="convert a Mitsuba 3 XML scene to a beamviz scene file")
    imp.add_argument("xml", type=Path, help="Mitsuba 3 scene file")
    imp.add_argument("-o", "--output", type=Path, required=True, help="scene file (TOML)")
    imp.add_argument("--lenient", action="store_true",
                     help="warn about what beamviz cannot simulate and leave it out")
    return parser


def _apply_overrides(scene: m.Scene, args: argparse.Namespace) -> m.Scene:
    """The scene with the film and render settings the command line gives (each command
    takes its share of the flags; a flag is named after the [render] key it sets)."""
    from beamviz.scene import schema
    from beamviz.scene.load import render_settings

    film = scene.film
    if getattr(args, "width", None) is not None:
        film = replace(film, width=args.width)
    if getattr(args, "height", None) is not None:
        film = replace(film, height=args.height)
    overrides = {key.name: getattr(args, key.name) for key in schema.RENDER.keys
                 if getattr(args, key.name, None) is not None}
    if getattr(args, "no_jitter", False):
        overrides["jitter"] = False
    settings = render_settings(overrides, base=scene.render, source="command line")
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


def _render_scene(args: argparse.Namespace):
    """The scene a render command names (a file, or `--from` an image's record) with the
    command line's overrides, and the record (or None). Settles --backend and --estimator:
    the record's where one is given, else gpu and bb1d."""
    from beamviz.output.record import read_record
    from beamviz.scene.load import load_scene

    if (args.scene is None) == (args.source_image is None):
        raise BeamvizInputError("render: give a scene, or --from an image to re-render (not "
                                "both)")
    record = None if args.source_image is None else read_record(args.source_image)
    scene = load_scene(args.scene) if record is None else record.scene()
    args.backend = args.backend or (record.backend if record else "gpu")
    args.estimator = args.estimator or (record.estimator if record else "bb1d")
    return _apply_overrides(scene, args), record


def _check_render_outputs(args: argparse.Namespace) -> None:
    """Every output of `render` can be written (before any work is done)."""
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


def _render(args: argparse.Namespace) -> int:
    from beamviz.accuracy.live import LiveError
    from beamviz.budget import check_memory
    from beamviz.checkpoint import Checkpoint, scene_hash
    from beamviz.cluster import NoWorkersLeftError, require_ray
    from beamviz.render import Renderer
    from beamviz.render_job import PassBook, StopRequest
    from beamviz.scene.prepare import prepare

    distributed = args.workers is not None or args.cluster is not None
    if distributed:
        require_ray("--cluster" if args.cluster is not None else "--workers")  # before any work
    _check_render_outputs(args)
    scene, record = _render_scene(args)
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
    renderer = (_start_cluster(args, scene, prepared) if distributed
                else Renderer(prepared, _make_backend(args.backend, prepared, args.estimator)))
    if resume is not None:
        renderer.average.restore(resume.total, resume.passes)
        renderer.last_radius = resume.radius
        if distributed:  # one process renders the passes kept ahead again instead
            renderer.restore_ahead(resume.ahead)

    def save_checkpoint() -> None:
        if args.checkpoint is not None and renderer.average.passes:
            Checkpoint(renderer.average.sum, renderer.average.passes, renderer.last_radius,
                       fingerprint, renderer.ahead if distributed else ()
                       ).save(args.checkpoint)

    with StopRequest().installed() as stop:
        book = PassBook(renderer, stop, save_checkpoint, args.checkpoint_every, live=live,
                        quiet=args.quiet, total=scene.render.passes,
                        desc=Path(scene.source).stem)
        t1 = time.perf_counter()
        failure = None
        try:
            renderer.run(scene.render.passes, time_budget=args.time_budget, on_pass=book)
        except KeyboardInterrupt:
            stop.signal = signal.SIGINT  # the pass in flight is dropped; the average is intact
        except NoWorkersLeftError as err:  # the passes merged before the last worker went
            failure = err
        finally:
            stop.passes_over = True  # a further Ctrl-C must not break the writes below
            book.close()
        return _finish_render(args, renderer, stop, prepare_s, time.perf_counter() - t1,
                              save_checkpoint, live, record, failure)


def _start_cluster(args: argparse.Namespace, scene: m.Scene, prepared):
    """The Ray workers of `--workers` / `--cluster`, each with its own backend."""
    from beamviz.cluster import ClusterRender, NoWorkersLeftError
    from beamviz.estimators.registry import check_supported

    try:
        check_supported(args.estimator, prepared.media, args.backend)
    except ValueError as err:
        raise BeamvizInputError(f"--estimator {args.estimator}: {err}") from None
    try:
        return ClusterRender(scene, prepared, backend=args.backend, estimator=args.estimator,
                             workers=args.workers, address=args.cluster)
    except NoWorkersLeftError as err:
        raise BackendUnavailableError(str(err)) from None


def _finish_render(args, renderer, stop, prepare_s, render_s, save_checkpoint, live, record,
                   failure: Exception | None = None) -> int:
    """Write the outputs and print the summary of a render that has stopped (`failure`: why
    it could not go on, an error once the outputs are written)."""
    from beamviz.render_job import summary_lines, write_outputs

    interrupted = stop.signal is not None
    done = renderer.average.passes
    if done:
        save_checkpoint()
        write_outputs(renderer, args.output, args.png, args.exposure, estimator=args.estimator,
                      complete=not interrupted and failure is None)
    renderer.close()
    for line in summary_lines(renderer, prepare_s=prepare_s, render_s=render_s,
                              output=args.output,
                              remade_from=record.path if record is not None else None,
                              live=live, reference=args.reference):
        print(line, file=sys.stderr)
    if failure is not None:
        held = f"{args.output} holds {done} passes" if done else "nothing written"
        print(f"beamviz: error: {failure}; {held}", file=sys.stderr)
        return EXIT_NO_BACKEND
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
                      save_dir=args.out_dir, beams_per_pass=args.beams_per_pass,
                      seed=args.seed, zoom=args.zoom, max_passes=args.passes,
                      visible=not args.hidden, preview_divisor=args.preview_divisor)


def _compare(args: argparse.Namespace) -> int:
    from beamviz.compare import run_compare
    from beamviz.estimators.registry import ESTIMATORS, GPU_ESTIMATORS
    from beamviz.gpu.context import GpuUnavailable
    from beamviz.output.exr import read_exr
    from beamviz.scene.load import load_scene

    given = args.estimators or ",".join(GPU_ESTIMATORS if args.backend == "gpu"
                                        else ("bb1d", "bp2d", "pp3d"))
    names = [n.strip() for n in given.split(",") if n.strip()]
    unknown = [n for n in names if n not in ESTIMATORS]
    if unknown or not names:
        raise BeamvizInputError(f"--estimators {given}: unknown {unknown}; known: "
                                f"{', '.join(ESTIMATORS)}")
    reference = None
    if args.reference is not None:
        if not args.reference.is_file():
            raise BeamvizInputError(f"--reference {args.reference}: file not found")
        reference = read_exr(args.reference)[0].astype(float)
    # The pass count is compare's own budget (per estimator), not the scene's.
    scene = _apply_overrides(load_scene(args.scene), argparse.Namespace(
        **{**vars(args), "passes": None}))
    args.out_dir.mkdir(parents=True, exist_ok=True)
    try:
        table = run_compare(scene, names, time_budget=args.time_budget, passes=args.passes,
                            reference=reference, out_dir=args.out_dir,
                            jitter=False if args.no_jitter else None, backend=args.backend,
                            quiet=args.quiet)
    except GpuUnavailable as err:
        raise BackendUnavailableError(f"{err} (use --backend cpu)") from None
    print(table)
    return 0


def _reference(args: argparse.Namespace) -> int:
    from beamviz.accuracy.reference import make_reference
    from beamviz.progress import progress_bar
    from beamviz.scene.load import load_scene

    _check_output(args.output, "-o")
    scene = _apply_overrides(load_scene(args.scene), argparse.Namespace(
        **{**vars(args), "seed": None}))  # --seed is Mitsuba's own
    with progress_bar(args.spp, desc=Path(scene.source).stem, unit="spp",
                      quiet=args.quiet) as bar:
        def progress(spp_done: int, seconds: float) -> None:
            bar.update(spp_done - bar.n)

        out = make_reference(scene, spp=args.spp, out=args.output, seed=args.seed,
                             variant=args.variant, progress=progress)
    print(out)
    return 0


def _converge(args: argparse.Namespace) -> int:
    from beamviz.accuracy.converge import run_converge
    from beamviz.accuracy.plots import require_matplotlib
    from beamviz.scene.load import load_scene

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
    # --passes caps each setting's run; the time budget decides the rest.
    scene = _apply_overrides(load_scene(args.scene), argparse.Namespace(
        **{**vars(args), "passes": None}))
    args.out_dir.mkdir(parents=True, exist_ok=True)
    print(run_converge(scene, reference=args.reference, time_budget=args.time_budget,
                       vary=vary, roi=args.roi, out_dir=args.out_dir, backend=args.backend,
                       max_passes=args.passes, quiet=args.quiet))
    return 0


def _bench(args: argparse.Namespace) -> int:
    from beamviz.bench import run_bench, run_camera_paths_bench, run_dsm_bench
    from beamviz.resources import data_folder
    from beamviz.scene.load import load_scene

    try:
        counts = [int(x) for x in args.beams_per_pass.split(",")]
    except ValueError:
        raise BeamvizInputError(f"--beams-per-pass {args.beams_per_pass}: expected integers "
                                "like 1000,10000") from None
    if not counts or min(counts) < 1:
        raise BeamvizInputError(f"--beams-per-pass {args.beams_per_pass}: every count must "
                                "be ≥ 1")
    size = getattr(args, "size", None)  # the old spelling: a square film
    width, height = (size, size) if size is not None else (args.width, args.height)
    if args.camera_paths:
        files = [args.scene] if args.scene else [data_folder("scenes") / f"{name}.toml"
                                                 for name in ("disco", "ocean")]
        scenes = [_apply_overrides(load_scene(f), argparse.Namespace(seed=args.seed))
                  for f in files]
        print(run_camera_paths_bench(scenes, width=CAMERA_PATHS_BENCH_WIDTH, paths=counts[0]))
        return 0
    default = "smoke_shaft" if args.dsm else "spotlight_fog"
    scene = load_scene(args.scene or data_folder("scenes") / f"{default}.toml")
    scene = _apply_overrides(scene, argparse.Namespace(width=width, height=height,
                                                       seed=args.seed))
    if args.dsm:
        print(run_dsm_bench(scene, resolutions=[16, 32, 64, 128], pass_counts=[1, 4, 16],
                            paths=counts[0], quiet=args.quiet))
        return 0
    print(run_bench(scene, path_counts=counts, quiet=args.quiet))
    return 0


def _scenes(args: argparse.Namespace) -> int:
    from beamviz.resources import bundled_scenes, scene_summary

    scenes = bundled_scenes()
    width = max(map(len, scenes), default=0)
    for name, path in scenes.items():
        print(f"{name:<{width}}  {scene_summary(path)}")
    return 0


def _schema(args: argparse.Namespace) -> int:
    from beamviz.scene.schema import json_schema_text

    if args.output is None:
        sys.stdout.write(json_schema_text())
        return 0
    _check_output(args.output, "-o")
    args.output.write_text(json_schema_text(), encoding="utf-8")
    return 0


def _import(args: argparse.Namespace) -> int:
    from beamviz.scene.mitsuba_import import import_scene

    _check_output(args.output, "-o")
    scene = import_scene(args.xml, args.output, lenient=args.lenient)
    print(f"{args.output}: {len(scene.lights)} lights, {len(scene.media)} media, "
          f"{len(scene.shapes)} shapes")
    return 0


def main(argv: list[str] | None = None) -> int:
    logging.basicConfig(level=logging.WARNING, format="beamviz: %(message)s")
    args = build_parser().parse_args(argv)
    try:
        commands = {"render": _render, "info": _info, "bench": _bench, "view": _view,
                    "compare": _compare, "reference": _reference, "converge": _converge,
                    "scenes": _scenes, "schema": _schema,
                    "import": _import}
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
