"""`beamviz bench`: throughput of the CPU shooter and the GPU beam pass, as ratios measured in
the same run (machines are noisy; ratios travel better than seconds).

- Shooter: beams/s and light paths/s of `shoot_pass`, against the raw Embree nearest-hit
  rate on the same scene (random rays from the lights), so the shooter's overhead over the
  ray engine is one number.
- GPU: ms per pass and beams/s of the beam splat for several beam counts at the bench
  resolution, and the ratio to a plain additive pass drawing the reference quads (the
  billboards with the 1 px guard band the pass used to draw) with a constant fragment (the
  fill-rate bound; tighter coverage of the real pass counts as a gain). Sample queries count
  the fragments the pass shades (its own quads, constant fragment) and those that
  contribute (not discarded by the kernel, range or occlusion tests).
- Pipeline: stage times of a progressive GPU render and the pass wall ÷ slowest stage.
- Camera paths (`--camera-paths`): ms per pass of the specular camera paths (CPU traced,
  the same code in both backends) against the CPU reference's primary rays, with the number
  of segments they evaluate.
- Memory: each report ends with the process's peak resident set size (`peak_rss_mb`).
"""

from __future__ import annotations

import itertools
import resource
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from beamviz.beams import BeamBatch
from beamviz.camera_trace import trace_camera
from beamviz.gpu.layouts import pack_beams
from beamviz.gpu.passes.beams import BeamSplatPass
from beamviz.progress import progress_bar
from beamviz.progressive import relative_widths
from beamviz.render import Renderer
from beamviz.render_cpu import CpuBackend
from beamviz.render_gpu import GpuBackend
from beamviz.scene.load import render_settings
from beamviz.scene.model import Scene
from beamviz.scene.prepare import PreparedScene, prepare
from beamviz.shoot.shooter import shoot_pass
from beamviz.tracing import FAR


@dataclass(frozen=True)
class GpuRow:
    paths: int
    beams: int
    ms_per_pass: float
    plain_ms_per_pass: float
    shaded_fragments: int = 0        # fragments the beam pass's quads cover
    contributing_fragments: int = 0  # of those, the ones its estimator does not discard

    @property
    def contributing_fraction(self) -> float:
        return self.contributing_fragments / max(self.shaded_fragments, 1)

    @property
    def beams_per_second(self) -> float:
        return self.beams / (self.ms_per_pass / 1e3)


# The raw cast rate and the shooter's are each the best over at least this much timed work.
# A batch of raw casts takes 25 ms and a shooter pass 6 ms: three of each would sample the
# shooter over a quarter of the time, and on a shared machine the fastest of three short
# runs mostly measures how busy the machine was (BENCHMARKS.md, "The bench's samples").
RATE_SECONDS = 0.3


def _best_in_turns(repeats: int, fns: list[Callable[[], object]],
                   min_seconds: float = 0.0) -> list[float]:
    """The shortest timed call of each of `fns`, called in turns: at least `repeats` rounds,
    and as many more as it takes for each one's calls to add up to `min_seconds`. Turns put
    all of them in the same stretch of time, so a busy spell of the machine falls on each
    alike (for ratios of GPU stages, which keep every core busy)."""
    best, spent, rounds = [np.inf] * len(fns), [0.0] * len(fns), 0
    while rounds < repeats or min(spent) < min_seconds:
        for k, fn in enumerate(fns):
            t0 = time.perf_counter()
            fn()
            seconds = time.perf_counter() - t0
            best[k], spent[k] = min(best[k], seconds), spent[k] + seconds
        rounds += 1
    return best


def _best_of(repeats: int, fn: Callable[[], object], min_seconds: float = 0.0) -> float:
    """The shortest of at least `repeats` timed calls of fn, and of as many more as it takes
    for them to add up to `min_seconds`."""
    return _best_in_turns(repeats, [fn], min_seconds)[0]


def raycast_rate(prepared: PreparedScene, n: int = 200_000) -> float:
    """Embree nearest hits per second for rays leaving the lights in random directions."""
    rng = np.random.default_rng(0)
    origins = prepared.lights.position[rng.integers(0, prepared.lights.count, n)]
    dirs = rng.normal(size=(n, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    seconds = _best_of(3, lambda: prepared.engine.intersect(origins, dirs), RATE_SECONDS)
    return n / seconds


def shooter_rate(prepared: PreparedScene, paths: int) -> tuple[float, float]:
    """(beams/s, light paths/s) of one pass of `paths` light paths (the best pass over
    RATE_SECONDS, as the raw rate)."""
    beams = len(shoot_pass(prepared, 1, paths).beams)
    seconds = _best_of(3, lambda: shoot_pass(prepared, 1, paths), RATE_SECONDS)
    return beams / seconds, paths / seconds


def gpu_rows(prepared: PreparedScene, path_counts: list[int], repeats: int = 3,
             on_row: Callable[[], None] | None = None) -> list[GpuRow]:
    backend = GpuBackend(prepared)
    plain = BeamSplatPass(backend.ctx, backend.shaders, kernel=prepared.settings.kernel,
                          plain_fill=True)
    fill = BeamSplatPass(backend.ctx, backend.shaders, kernel=prepared.settings.kernel,
                         fill_only=True)
    samples = backend.ctx.query(samples=True)
    cam = prepared.camera
    radius = prepared.settings.radius
    rows = []
    try:
        frame = trace_camera(prepared, (0.0, 0.0))
        backend.camera_textures.upload(frame.walk, prepared.media.sigma_t_uniform,
                                       interval=backend.reads_camera_interval)
        if backend.grid is not None:  # grid media: the pass reads a deep shadow map
            backend.build_grid_maps(1, radius, cam)
        for paths in path_counts:
            beams: BeamBatch = shoot_pass(prepared, 1, paths).beams
            instances = pack_beams(beams, cam.position, prepared.media,
                                   relative_widths(beams, prepared.settings))
            draws, counts = [], []
            for splat in (backend.beam_pass, plain, fill):
                def draw(splat=splat, instances=instances):
                    splat.upload(instances)
                    backend.target.clear()
                    with samples:
                        splat.execute(backend.target, backend.camera_textures.surface_distance,
                                      backend.camera_textures, cam, radius, (0.0, 0.0),
                                      backend.near, backend.far)
                    backend.ctx.finish()
                draw()  # warm-up: shader compile, buffer growth
                counts.append(samples.samples)
                draws.append(draw)
            beam_s, plain_s = _best_in_turns(repeats, draws[:2])
            rows.append(GpuRow(paths, len(beams), beam_s * 1e3, plain_s * 1e3,
                               shaded_fragments=counts[2], contributing_fragments=counts[0]))
            if on_row is not None:
                on_row()
    finally:
        fill.release()
        plain.release()
        backend.close()
    return rows


PIPELINE_PASSES = 4  # passes of the timed progressive run (after one warm-up pass)


def pipeline_rows(prepared: PreparedScene, paths: int,
                  passes: int = PIPELINE_PASSES) -> list[tuple[str, str]]:
    """Stage times per pass of a progressive GPU render (`Renderer.run`, which shoots the
    next pass while the GPU draws this one) and the ratios the critical path is judged by:
    the pass wall time against its slowest stage, and the CPU work of the GPU stage
    (camera rays, upload packing, readback, accumulation) against its raster time. The grid
    media's deep shadow maps are GPU work with a stage of their own ("grid maps", which
    includes waiting for the 4-byte far distance of each map)."""
    scene = replace(prepared.scene, render=render_settings({"beams_per_pass": paths},
                                                           base=prepared.settings))
    p = replace(prepared, scene=scene)
    renderer = Renderer(p, GpuBackend(p))
    try:
        renderer.run(1)  # warm-up: shader compiles, buffer growth
        before = dict(renderer.backend.stage_seconds)
        counters = dict(renderer.counters.values)
        t0 = time.perf_counter()
        renderer.run(1 + passes)
        wall = (time.perf_counter() - t0) / passes
        stages = {k: (v - before.get(k, 0.0)) / passes
                  for k, v in renderer.backend.stage_seconds.items()}
        shoot = (renderer.counters.values["Time/shoot s"] - counters["Time/shoot s"]) / passes
        gpu = (renderer.counters.values["Time/gpu s"] - counters["Time/gpu s"]) / passes
    finally:
        renderer.close()
    accumulate = max(gpu - sum(stages.values()), 0.0)
    cpu_side = sum(stages.get(k, 0.0) for k in ("camera", "upload", "readback")) + accumulate
    ms = [(f"{name} ms per pass", f"{seconds * 1e3:.1f}") for name, seconds in (
        ("shoot (worker thread)", shoot),
        *((f"gpu backend: {k}", v) for k, v in stages.items()),
        ("gpu backend: accumulate and firewall", accumulate), ("pass wall", wall))]
    return [*ms, ("pass wall ÷ slowest stage", f"{wall / max(shoot, gpu):.2f}"),
            ("CPU outside shooting ms per pass", f"{cpu_side * 1e3:.1f}"),
            ("CPU outside shooting ÷ raster",
             f"{cpu_side / max(stages.get('raster', 0.0), 1e-12):.3f}")]


def camera_move_rows(prepared: PreparedScene, paths: int) -> list[tuple[str, str]]:
    """The viewer's cost of a camera move: the time from the move to its first pass (prepare
    the new view, a backend for it, one pass) against a steady pass, with the backend kept
    (`prepare(reuse=)`, `GpuBackend.adopt`, as the viewer does) and rebuilt from scratch.
    The steady passes and the moves (back and forth between two views) are each the best of
    3, so that neither side of the ratio is one sample against the other's best."""
    scene = replace(prepared.scene, render=render_settings({"beams_per_pass": paths},
                                                           base=prepared.settings))
    first = prepare(scene)
    cam = scene.camera
    step = 0.01 * first.extent
    moved = replace(scene, camera=replace(cam, position=tuple(
        float(x) + step for x in cam.position)))
    view, backend, kept = first, GpuBackend(first), True

    def move(target: Scene) -> None:
        nonlocal view, backend, kept
        view = prepare(target, reuse=view)
        if not backend.adopt(view):
            kept = False
            backend.close()
            backend = GpuBackend(view)
        Renderer(view, backend).run_pass(1)

    try:
        renderer = Renderer(first, backend)
        renderer.run_pass(1)  # warm-up: shader compiles, buffer growth
        steady = _best_of(3, lambda: renderer.run_pass(2))
        targets = itertools.cycle([moved, scene])
        adopted = _best_of(3, lambda: move(next(targets)))
        t0 = time.perf_counter()
        fresh_view = prepare(moved)
        fresh = GpuBackend(fresh_view, backend.ctx)
        try:
            Renderer(fresh_view, fresh).run_pass(1)
        finally:
            fresh.close()
        rebuilt = time.perf_counter() - t0
    finally:
        backend.close()
    note = "" if kept else " (the backend could not be kept)"
    return [("camera move: first new pass ÷ steady pass", f"{adopted / steady:.2f}{note}"),
            ("camera move, everything rebuilt: first new pass ÷ steady pass",
             f"{rebuilt / steady:.2f}")]


def peak_rss_mb() -> float:
    """Peak resident set size of this process so far, MB. GL driver memory (llvmpipe's
    textures, JIT code) is native, so tracemalloc would not see it. On Linux the kernel's
    VmHWM of this process image; getrusage's ru_maxrss elsewhere (on Linux it would also
    count the parent's memory at the fork of a child started by a large process)."""
    try:
        with open("/proc/self/status") as status:
            for line in status:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 2**10
    except OSError:
        pass
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return peak / 2**20 if sys.platform == "darwin" else peak / 2**10


def _film(scene: Scene) -> str:
    return f"{scene.film.width}×{scene.film.height}"


def _peak_line(scene: Scene) -> str:
    return f"Peak RSS of the run ({scene.source} at {_film(scene)}): {peak_rss_mb():.0f} MB."


def run_bench(scene: Scene, *, path_counts: list[int], quiet: bool = True) -> str:
    """Run every measurement at the scene's film size and return a Markdown report."""
    prepared = prepare(scene)
    bar = progress_bar(4 + len(path_counts), desc="bench", unit="step", quiet=quiet)
    rays = raycast_rate(prepared)
    bar.update(1)
    beams_s, paths_s = shooter_rate(prepared, max(path_counts))
    bar.update(1)
    lines = [
        f"Scene `{scene.source}` at {_film(scene)}.",
        "",
        "| CPU stage | rate |",
        "|---|---|",
        f"| Embree nearest hits (random rays from the lights) | {rays / 1e6:.2f} M rays/s |",
        f"| shooter, {max(path_counts)} light paths per pass | {beams_s / 1e6:.3f} M beams/s, "
        f"{paths_s / 1e6:.3f} M paths/s |",
        "",
        "| light paths/pass | beams/pass | beam pass ms | M beams/s | plain fill ms | "
        "beam ÷ plain | M fragments shaded | contributing fraction |",
        "|---|---|---|---|---|---|---|---|",
    ]
    rows = gpu_rows(prepared, path_counts, on_row=lambda: bar.update(1))
    for row in rows:
        lines.append(f"| {row.paths} | {row.beams} | {row.ms_per_pass:.1f} | "
                     f"{row.beams_per_second / 1e6:.3f} | {row.plain_ms_per_pass:.1f} | "
                     f"{row.ms_per_pass / row.plain_ms_per_pass:.2f} | "
                     f"{row.shaded_fragments / 1e6:.2f} | {row.contributing_fraction:.3f} |")
    # The critical path in one table, under stable labels.
    paths = min(10_000, max(path_counts))
    widest = max(rows, key=lambda row: row.paths)
    pipeline = pipeline_rows(prepared, paths)
    bar.update(1)
    camera_move = camera_move_rows(prepared, paths)
    bar.update(1)
    bar.close()
    summary = [
        *pipeline,
        ("shooter beams/s ÷ raw ray-cast rate", f"{beams_s / rays:.3f}"),
        (f"beam ÷ plain ({widest.paths} light paths)",
         f"{widest.ms_per_pass / widest.plain_ms_per_pass:.2f}"),
        (f"contributing fraction of shaded beam fragments ({widest.paths} light paths)",
         f"{widest.contributing_fraction:.3f}"),
        *camera_move,
        ("peak RSS of the run, MB", f"{peak_rss_mb():.0f}"),
    ]
    lines += ["", f"Critical path, {paths} light paths per pass:", "",
              "| measure | value |", "|---|---|"]
    lines += [f"| {label} | {value} |" for label, value in summary]
    return "\n".join(lines)


def run_dsm_bench(scene: Scene, *, resolutions: list[int], pass_counts: list[int],
                  paths: int, quiet: bool = True) -> str:
    """Deep shadow map cost and accuracy: for each map resolution, the GPU's relative RMSE
    against the CPU reference (per-pixel ray marching) after each pass count, with the same
    seed, so both see the same beams and the difference is the map's alone; and the GPU's
    ms per pass (map build and upload included)."""
    scene = replace(scene, render=render_settings({"beams_per_pass": paths}, base=scene.render))
    prepared = prepare(scene)
    bar = progress_bar(1 + len(resolutions), desc="bench --dsm", unit="step", quiet=quiet)
    cpu = Renderer(prepared, CpuBackend(prepared))
    references = {}
    for n in sorted(pass_counts):
        cpu.run(n)
        references[n] = cpu.image
    bar.update(1)
    lines = [f"Scene `{scene.source}` at {_film(scene)}, {paths} light paths per pass; "
             "relative RMSE of the GPU against the CPU reference after N passes.", "",
             "| map texels (pass 1) | " + " | ".join(f"N = {n}" for n in sorted(pass_counts))
             + " | ms per pass |", "|---" * (len(pass_counts) + 2) + "|"]
    for resolution in resolutions:
        p = prepare(replace(scene, render=render_settings(
            {"dsm_resolution": resolution, "dsm_slices": resolution}, base=scene.render)))
        gpu = Renderer(p, GpuBackend(p))
        errors = []
        try:
            t0 = time.perf_counter()
            for n in sorted(pass_counts):
                gpu.run(n)
                ref = references[n]
                errors.append(float(np.sqrt(np.mean((gpu.image - ref) ** 2))
                                    / np.sqrt(np.mean(ref**2))))
            ms = (time.perf_counter() - t0) / max(pass_counts) * 1e3
        finally:
            gpu.close()
        lines.append(f"| {resolution}² | " + " | ".join(f"{e:.2%}" for e in errors)
                     + f" | {ms:.0f} |")
        bar.update(1)
    bar.close()
    lines += ["", _peak_line(scene)]
    return "\n".join(lines)


CAMERA_PATH_PASSES = 3  # passes timed per scene (after one warm-up pass)


def segment_pairs(ctx, shaders, segments, beams: BeamBatch, prepared: PreparedScene,
                  radius: float) -> tuple[float, np.ndarray]:
    """One brute-force GPU compute pass (shaders/bench/segment_pairs.glsl) of the camera
    `segments` (`camera_paths.Segments`) against every beam, the other way to give the GPU
    backend its secondary segments (docs/estimators.md): its ms (after a warm-up run) and
    the medium radiance (S, 3) it gives each segment."""
    media = prepared.media
    end = np.where(np.isfinite(segments.walk.end_t), segments.walk.end_t, FAR)
    seg = np.zeros((len(end), 8), np.float32)
    seg[:, 0:3], seg[:, 3], seg[:, 4:7] = segments.origins, end, segments.directions
    medium = beams["medium"]
    rec = np.zeros((len(beams), 12), np.float32)
    rec[:, 0:3], rec[:, 3] = beams["origin"], beams["length"]
    rec[:, 4:7], rec[:, 7] = beams["direction"], media.g[medium]
    with np.errstate(under="ignore"):
        rec[:, 8:11] = beams["power"] * media.sigma_s[medium]
    rec[:, 11] = media.sigma_t_uniform[medium].mean(axis=1)
    shader = shaders.compute(ctx, "bench/segment_pairs.glsl")
    buffers = [ctx.buffer(seg.tobytes()), ctx.buffer(rec.tobytes()),
               ctx.buffer(reserve=max(len(end), 1) * 16)]
    try:
        for binding, buffer in enumerate(buffers):
            buffer.bind_to_storage_buffer(binding)
        shader["u_segments"], shader["u_beams"] = len(end), len(beams)
        shader["u_radius"] = radius
        groups = max(1, -(-len(end) // 64))

        def run() -> None:
            shader.run(groups)
            ctx.finish()

        run()
        ms = _best_of(1, run) * 1e3
        radiance = np.frombuffer(buffers[2].read(), np.float32).reshape(-1, 4)[:len(end), :3]
        return ms, radiance.copy()
    finally:
        for buffer in buffers:
            buffer.release()


def run_camera_paths_bench(scenes: list[Scene], *, width: int, paths: int) -> str:
    """Per scene at `width` px wide (its own aspect): ms per pass of the CPU backend's
    primary rays (every pixel's Beam×Beam 1D and surfaces) and of its camera paths stage,
    the camera segments per pass (beamviz/camera_paths.py), and what a GPU compute pass
    over those segments would cost instead (`segment_pairs`, every segment against every
    beam, on this machine's GL driver)."""
    from beamviz.camera_paths import joined, trace_paths
    from beamviz.gpu.context import create_headless
    from beamviz.gpu.shaders import ShaderLibrary
    from beamviz.shoot.rng import STREAM_CAMERA_PATHS, pass_rng

    ctx, shaders = create_headless(), ShaderLibrary()
    lines = [f"{paths} light paths per pass, {width} px wide, CPU backend, "
             f"mean of {CAMERA_PATH_PASSES} passes after a warm-up pass; the compute pass "
             f"on {ctx.info['GL_RENDERER']}.", "",
             "| scene | pixels | camera segments/pass | primary rays ms/pass | "
             "camera paths ms/pass | compute pass, all segment-beam pairs, ms |",
             "|---|---|---|---|---|---|"]
    for scene in scenes:
        height = max(1, round(width * scene.film.height / scene.film.width))
        scene = replace(scene, film=replace(scene.film, width=width, height=height),
                        render=render_settings({"beams_per_pass": paths}, base=scene.render))
        prepared = prepare(scene)
        renderer = Renderer(prepared, CpuBackend(prepared))
        renderer.run(1)
        before = dict(renderer.backend.stage_seconds)
        renderer.run(1 + CAMERA_PATH_PASSES)
        ms = {k: (v - before[k]) / CAMERA_PATH_PASSES * 1e3
              for k, v in renderer.backend.stage_seconds.items()}
        frame = trace_camera(prepared, (0.0, 0.0), shade_surfaces=False)
        levels = trace_paths(prepared, prepared.camera.position, frame.directions, frame.walk,
                             frame.grid_depth,
                             pass_rng(prepared.settings.seed, 1, STREAM_CAMERA_PATHS))
        segments = sum(len(level.pixel) for level in levels)
        beams = shoot_pass(prepared, 1, paths).beams
        compute_ms = (segment_pairs(ctx, shaders, joined(levels), beams, prepared,
                                    prepared.settings.radius)[0] if levels else 0.0)
        lines.append(f"| `{Path(scene.source).name}` | {width}×{height} | {segments} | "
                     f"{ms['primary rays']:.0f} | {ms['camera paths']:.0f} | "
                     f"{compute_ms:.0f} ({segments * len(beams) / 1e6:.0f} M pairs) |")
    ctx.release()
    lines += ["", f"Peak RSS of the run: {peak_rss_mb():.0f} MB."]
    return "\n".join(lines)
