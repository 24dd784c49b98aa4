"""The viewer application: `run_viewer()` opens a window and runs the progressive loop.

It owns the schedule, not the passes. Per loop iteration, on the main thread:

1. poll input (viewer/window.py) and feed it to the controller (viewer/controller.py); let
   the script (viewer/script.py) fire the events that are due;
2. if the controller's generation moved (camera, film, α or beams per pass changed), hand the
   new authored scene to the worker (viewer/pipeline.py), which prepares it and shoots
   pass 1, 2, ... with `shoot_pass` -- the headless renderer's own shooter;
3. take the next shot pass, if one is ready, and evaluate it with `GpuBackend.render_pass`
   with `Renderer.radius(i)` and `pass_jitter(prepared, i)`, then add it to
   `Renderer.average` (`Renderer.accumulate`, the half of `Renderer.run_pass` after the shoot);
4. draw the average (viewer/display.py) and the overlay (viewer/overlay.py), swap;
5. between passes, look at the scene file (viewer/scene_watch.py): an edit that loads
   restarts the progression on it, a broken one leaves its error in the overlay.

So the image after N passes of a camera is the headless `Renderer(...).run(N)` image of that
camera; only who runs the shooter and when differs.
"""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np

from beamviz.errors import BeamvizInputError
from beamviz.gpu.context import GpuUnavailable
from beamviz.gpu.shaders import ShaderLibrary
from beamviz.output.exr import write_exr
from beamviz.output.metadata import image_metadata
from beamviz.output.png import write_png, write_rgb8_png
from beamviz.render import Renderer, shoot_for_pass
from beamviz.render_gpu import GpuBackend
from beamviz.scene import model as m
from beamviz.scene.load import MAX_FILM_SIZE, load_scene, render_settings
from beamviz.scene.prepare import PreparedScene, prepare
from beamviz.shoot.shooter import ShotPass
from beamviz.viewer.controller import (
    DEFAULT_GAMMA,
    PREVIEW_DIVISOR,
    PassTiming,
    ViewerController,
    view_of,
)
from beamviz.viewer.display import DisplayPass
from beamviz.viewer.font import font_atlas, printable
from beamviz.viewer.overlay import OverlayPass, compose
from beamviz.viewer.pipeline import PassResult, SceneRejectedError, ShooterWorker
from beamviz.viewer.scene_watch import SceneWatcher, file_sha256
from beamviz.viewer.script import ScriptEvent, ScriptPlayer, load_script

EXIT_OK = 0
EXIT_NO_DISPLAY = 3  # the CLI's EXIT_NO_BACKEND: no window / GL 4.5 context
EXIT_INTERRUPTED = 130
IDLE_WAIT_S = 0.1  # longest sleep between frames with nothing to do (the overlay's clock)
RESIZE_WAIT_S = 5.0  # a scripted resize gives up waiting for the window after this


# The viewer runs the headless renderer's two halves of a pass apart: `shoot_for_pass` in its
# worker thread, `Renderer.accumulate` on the main thread.


def shoot_for_gpu(prepared: PreparedScene, pass_index: int) -> ShotPass:
    """The worker's job for one pass: the headless renderer's shoot for the GPU backend."""
    return shoot_for_pass(prepared, pass_index, needs_points=GpuBackend.needs_points)


class ViewPreparer:
    """`prepare` for the worker's progressions: a camera move, a film resize or a change of
    α or photons per pass keeps the last scene's tables and ray engine (`prepare(reuse=)`)."""

    def __init__(self) -> None:
        self.last: PreparedScene | None = None

    def __call__(self, scene: m.Scene) -> PreparedScene:
        self.last = prepare(scene, reuse=self.last)
        return self.last


def _next_free_stem(folder: Path, stem: str, kind: str) -> Path:
    for n in range(1, 100_000):
        base = folder / f"{stem}-{kind}-{n:03d}"
        if not any(base.with_suffix(s).exists() for s in (".exr", ".png", ".json")):
            return base
    raise BeamvizInputError(f"{folder}: too many saved files {stem}-{kind}-*")


class ViewerApp:
    """The window, the worker, the renderer of the current progression, and the loop."""

    def __init__(self, scene: m.Scene, *, save_dir: Path, events: Sequence[ScriptEvent] = (),
                 zoom: int | None = None, visible: bool = True,
                 max_passes: int | None = None, preview_divisor: int = PREVIEW_DIVISOR,
                 file_scene: m.Scene | None = None, scene_sha256: str | None = None) -> None:
        """`scene`, `file_scene` and `scene_sha256` as in `ViewerController`."""
        from beamviz.viewer.window import Window  # glfw only once a window is wanted

        self.controller = ViewerController(scene, zoom=zoom, preview_divisor=preview_divisor,
                                           file_scene=file_scene, scene_sha256=scene_sha256)
        self.watcher = SceneWatcher(Path(scene.source), scene_sha256)
        self.save_dir = save_dir
        self.player = ScriptPlayer(list(events))
        self.max_passes = max_passes
        c = self.controller
        name = Path(scene.source).stem
        self.window = Window(*c.framebuffer, f"beamviz view - {name}", visible=visible)
        try:
            self.ctx = self.window.ctx
            fb = self.window.framebuffer_size
            if fb != c.framebuffer and fb[0] > 0:  # e.g. a HiDPI screen: keep the film
                c.zoom = max(1, round(fb[0] / c.film[0]))
                c.framebuffer, c.window_height = fb, fb[1]
            self.shaders = ShaderLibrary()
            self.display = DisplayPass(self.ctx, self.shaders)
            self.atlas = font_atlas()
            self.overlay = OverlayPass(self.ctx, self.shaders, self.atlas)
        except BaseException:
            self.window.close()
            raise
        self.renderer: Renderer | None = None
        self.renderer_generation = 0
        # At most two backends, by film size (the preview's and the full film's).
        self.backends: dict[tuple[int, int], GpuBackend] = {}
        self._last_size: tuple[int, int] | None = None
        self.worker = ShooterWorker(ViewPreparer(), shoot_for_gpu, notify=self.window.wake,
                                    max_passes=max_passes)
        self.quit = False
        self._dirty = True  # something changed since the last frame
        self._last_frame = 0.0
        self._resize_target: tuple[tuple[int, int], float] | None = None

    # -- the loop --------------------------------------------------------------------------

    def run(self) -> int:
        try:
            while not self.quit and not self.window.should_close:
                self._handle(self.window.poll())
                self._play_script()
                if self.quit or self.window.should_close:
                    break
                self._watch_scene()
                self._dirty |= self.controller.settle()
                self._sync_worker()
                did_pass = self._accumulate()
                if did_pass or self._dirty or self._since_frame() >= IDLE_WAIT_S:
                    self._frame()
                if not did_pass and not self._script_ready():
                    self._handle(self.window.wait(IDLE_WAIT_S))
            return EXIT_OK
        except KeyboardInterrupt:
            return EXIT_INTERRUPTED
        finally:
            self.close()

    def _since_frame(self) -> float:
        return time.perf_counter() - self._last_frame

    def _handle(self, events: list[tuple]) -> None:
        c = self.controller
        self._dirty |= bool(events)
        for event in events:
            kind = event[0]
            if kind == "key":
                self._command(c.key(event[1], event[2]))
            elif kind == "drag":
                c.drag(event[1], event[2], event[3], event[4])
            elif kind == "scroll":
                c.scroll(event[1])
            elif kind == "resize":
                c.resize(event[1], event[2])

    def _command(self, command: str | None) -> None:
        if command == "save":
            self.save()
        elif command == "screenshot":
            self.screenshot_with_image()
        elif command == "quit":
            self.quit = True

    def _script_ready(self) -> bool:
        """Whether the script has an event to fire now (so the loop must not sleep)."""
        p = self.player
        if p.finished or self._resize_target is not None:
            return False
        return p.events[p.position].after_pass <= self.controller.full_passes

    def _play_script(self) -> None:
        c = self.controller
        if self._resize_target is not None:
            size, deadline = self._resize_target
            if c.framebuffer != size and time.perf_counter() < deadline:
                return  # wait for the window system to apply the resize
            if c.framebuffer != size:
                print(f"beamviz: warning: the window did not become {size[0]}x{size[1]}; "
                      f"it is {c.framebuffer[0]}x{c.framebuffer[1]}", file=sys.stderr)
            self._resize_target = None
        while (not self.quit and not self.window.should_close
               and (event := self.player.due(c.full_passes)) is not None):
            action, value = event.action, event.value
            self._dirty = True
            if action == "key":
                self._command(c.key(value, event.mods))
            elif action == "mouse_drag":
                c.drag(value[0], value[1], event.button, event.mods)
            elif action == "scroll":
                c.scroll(value)
            elif action == "resize":
                self.window.set_size(*value)
                self._resize_target = (tuple(value), time.perf_counter() + RESIZE_WAIT_S)
                self._handle(self.window.poll())
                if c.framebuffer != tuple(value):
                    return
                self._resize_target = None
            elif action == "screenshot":
                self.screenshot(self.save_dir / value)
            elif action == "dump":
                self._write_json(self.save_dir / value, c.snapshot())
            elif action == "write_scene":
                Path(c.base.source).write_bytes((self.save_dir / value).read_bytes())
                self._watch_scene(now=True)  # the next event sees the reload's restart
            elif action == "close":
                self.window.request_close()
            elif action == "quit":
                self.quit = True

    def _watch_scene(self, *, now: bool = False) -> None:
        """Live reload: restart on the scene file's new content, or keep the scene shown and
        say why the content was rejected."""
        change = self.watcher.check(now=now)
        if change is None:
            return
        self._dirty = True
        if change.scene is None:
            print(f"beamviz: warning: the scene file was not reloaded: {change.error}",
                  file=sys.stderr)
            self.controller.reload_failed(printable(change.error))
            return
        self.controller.reload(change.scene, change.sha256)

    def _sync_worker(self) -> None:
        c = self.controller
        if self.worker.generation != c.generation:
            self.worker.restart(c.generation, c.scene())

    def _accumulate(self) -> bool:
        """Evaluate and add the next shot pass, if the worker has one ready."""
        c = self.controller
        try:
            result = self.worker.take()
        except SceneRejectedError as err:
            if not c.reload_rejected(printable(str(err))):
                raise  # the scene the viewer started on: an input error, as from the CLI
            print(f"beamviz: warning: the scene file was not reloaded: {err}", file=sys.stderr)
            self._dirty = True
            return False
        if self.worker.generation == c.generation:
            c.worker_progress(self.worker.shot_passes)
        if result is None or result.generation != c.generation:
            return False
        renderer = self._renderer_for(result)
        backend = renderer.backend
        assert result.pass_index == renderer.average.passes + 1, "passes arrive in order"
        before = dict(backend.stage_seconds)
        dropped_before = renderer.counters.values["Firewall/non-finite pixels dropped"]
        t0 = time.perf_counter()
        renderer.accumulate(result.pass_index, result.shot, result.shoot_seconds)
        dropped = int(renderer.counters.values["Firewall/non-finite pixels dropped"]
                      - dropped_before)
        self.display.upload(renderer.average.mean)
        t1 = time.perf_counter()
        delta = {k: backend.stage_seconds[k] - before.get(k, 0.0) for k in backend.stage_seconds}
        gl = sum(delta.get(k, 0.0) for k in ("grid maps", "upload", "raster", "readback"))
        camera = delta.get("camera", 0.0)
        paths = delta.get("camera paths", 0.0)
        timing = PassTiming(shoot=result.shoot_seconds, camera=camera, gl=gl,
                            accumulate=max(t1 - t0 - gl - camera - paths, 0.0),
                            prepare=result.prepare_seconds, camera_paths=paths)
        c.pass_done(result.pass_index, photons=result.shot.paths, beams=len(result.shot.beams),
                    radius=renderer.last_radius, timing=timing, dropped_pixels=dropped,
                    dropped_beams=result.shot.beams.dropped_nonfinite)
        return True

    def _renderer_for(self, result: PassResult) -> Renderer:
        """The renderer of `result`'s progression: a new one (with a fresh average) on the
        first pass of a generation, on a backend that keeps its GL resources across camera
        moves (`GpuBackend.adopt`): one per film size, so the preview and the full film each
        keep theirs."""
        if self.renderer is not None and self.renderer.prepared is result.prepared:
            return self.renderer
        prepared = result.prepared
        size = (prepared.camera.width, prepared.camera.height)
        backend = self.backends.pop(size, None)
        if backend is None or not backend.adopt(prepared):
            if backend is not None:
                backend.close()
            # The viewer's shader library keeps the programs compiled across backends.
            backend = GpuBackend(prepared, self.ctx, shaders=self.shaders)
        for other in [k for k in self.backends if k != self._last_size]:
            self.backends.pop(other).close()
        self.backends[size] = backend
        self._last_size = size
        self.renderer = Renderer(prepared, backend)
        self.renderer_generation = result.generation
        return self.renderer

    def _release_renderer(self) -> None:
        for backend in self.backends.values():
            backend.close()
        self.backends = {}
        self.renderer = None

    def _frame(self) -> None:
        """Draw and show a frame: after every pass and every input, and at least every
        IDLE_WAIT_S (the overlay's clocks), but not more often, to leave the CPU to the
        passes."""
        t0 = time.perf_counter()
        self.draw()
        self.window.swap()
        self._last_frame = time.perf_counter()
        self._dirty = False
        self.controller.frame_done(self._last_frame - t0)

    def draw(self) -> None:
        """Draw the current average and the overlay into the window's back buffer."""
        c = self.controller
        size = self.window.framebuffer_size
        if size[0] < 1 or size[1] < 1:
            return  # minimised
        screen = self.ctx.screen
        self.display.execute(screen, size, c.exposure, c.gamma)
        if c.show_overlay:
            stats = c.overlay_lines()
            help_lines = c.help_lines() if c.show_help else []
            self.overlay.execute(screen, size, compose(stats, help_lines, self.atlas, size))

    # -- outputs ---------------------------------------------------------------------------

    def _savable(self) -> tuple[Renderer, dict] | None:
        """The renderer of the view shown and its image's metadata, or None (the overlay's
        status says why there is nothing to save)."""
        c = self.controller
        r = self.renderer
        if c.preview:
            c.status = "the camera is moving: saves are made at full resolution once it rests"
            return None
        if r is None or self.renderer_generation != c.generation or r.average.passes == 0:
            c.status = "nothing to save yet: no pass of this view has finished"
            return None
        meta = {**image_metadata(r.prepared, passes=r.average.passes, backend=r.backend.name,
                                 estimator=r.backend.estimator), "viewer": "yes"}
        # The bytes the scene shown was loaded from: the file may hold a later, broken edit.
        meta["scene_sha256"] = c.scene_sha256 or "none"
        return r, meta

    def save(self) -> list[Path]:
        """Write the current average as EXR (linear), PNG (as displayed) and JSON (the view:
        camera, film, settings, passes), named <scene>-view-NNN.* in the save folder; the
        EXR header and the PNG's text chunks hold the image's metadata."""
        c = self.controller
        if (savable := self._savable()) is None:
            return []
        r, meta = savable
        mean = r.average.mean
        base = _next_free_stem(self.save_dir, Path(c.base.source).stem, "view")
        # The view is described from the scene the passes were computed in.
        view = {**c.snapshot(), **view_of(r.prepared.scene), "passes": r.average.passes}
        # What `render --from` needs to check and remake the image, as the EXR says it.
        view.update({key: meta[key] for key in ("scene", "scene_sha256", "estimator")})
        exr, png, sidecar = (base.with_suffix(s) for s in (".exr", ".png", ".json"))
        write_exr(exr, mean, meta)
        # The PNG is what the window shows: the display pass's curve is the PNG tonemap of
        # (saturated, exposed radiance)^(GAMMA_REF / gamma).
        with np.errstate(under="ignore"):
            shown = np.clip(mean * 2.0 ** c.exposure, 0.0, 1.0) ** (DEFAULT_GAMMA / c.gamma)
        write_png(png, shown, metadata=meta)
        c.saved.append(exr)
        c.status = f"saved {exr.name} (+ .png, .json) after {r.average.passes} passes"
        view["files"] = {"exr": exr.name, "png": png.name}
        view["saved"] = [str(path) for path in c.saved]
        self._write_json(sidecar, view)
        return [exr, png, sidecar]

    def screenshot_with_image(self) -> list[Path]:
        """The screenshot key: the window as it looks (overlay included) as PNG, and the
        average behind it as EXR, named <scene>-shot-NNN.* in the save folder, both with
        the image's metadata (as `save` writes it)."""
        c = self.controller
        if (savable := self._savable()) is None:
            return []
        r, meta = savable
        base = _next_free_stem(self.save_dir, Path(c.base.source).stem, "shot")
        exr, png = base.with_suffix(".exr"), base.with_suffix(".png")
        write_exr(exr, r.average.mean, meta)
        write_rgb8_png(png, self.window_pixels(), metadata=meta)
        c.saved.append(png)
        c.status = f"screenshot {png.name} (+ .exr) after {r.average.passes} passes"
        return [exr, png]

    def window_pixels(self) -> np.ndarray:
        """Draw a frame and read the window framebuffer back: (H, W, 3) uint8, row 0 at the
        top."""
        self.draw()
        width, height = self.window.framebuffer_size
        data = self.ctx.screen.read(viewport=(0, 0, width, height), components=3)
        return np.frombuffer(data, np.uint8).reshape(height, width, 3)[::-1]

    def screenshot(self, path: Path) -> None:
        """The script's screenshot: the window framebuffer (overlay included) as a PNG."""
        write_rgb8_png(path, self.window_pixels())

    @staticmethod
    def _write_json(path: Path, data: dict) -> None:
        path.write_text(json.dumps(data, indent=2) + "\n", encoding="utf-8")

    def close(self) -> None:
        self.worker.stop()
        self._release_renderer()
        self.display.release()
        self.overlay.release()
        self.window.close()


def _check_size(value: int | None, flag: str) -> None:
    if value is not None and not 1 <= value <= MAX_FILM_SIZE:
        raise BeamvizInputError(f"{flag} must be in 1..{MAX_FILM_SIZE}, got {value}")


def run_viewer(scene_path: Path, *, width: int | None = None, height: int | None = None,
               script: Path | None = None, save_dir: Path = Path("."),
               beams_per_pass: int | None = None, seed: int | None = None,
               zoom: int | None = None, max_passes: int | None = None, visible: bool = True,
               preview_divisor: int = PREVIEW_DIVISOR) -> int:
    """Open the interactive viewer on `scene_path`; return the exit status.

    Parameters
    ----------
    scene_path : the scene (TOML).
    width, height : film size in pixels (default: the scene's [film]); the window is the
        film × `zoom`, and resizing the window resizes the film.
    script : a file of timed input events (see beamviz/viewer/script.py), replayed through
        the interactive code paths; without one the viewer runs until closed.
    save_dir : where S (and the script's screenshot/dump) write; must exist.
    beams_per_pass : light paths per pass (default: the scene's).
    seed : base seed (default: the scene's).
    zoom : window pixels per film pixel (default: enough for a window ≥ 512 pixels wide).
    max_passes : stop shooting after this many passes of a view (default: never).
    visible : False opens a hidden window (the loop, input and saving work the same).
    preview_divisor : while the camera moves, passes render a film this many times smaller
        each way, back to full resolution once it rests (1: always full resolution).

    Returns
    -------
    0 after a clean close or quit, 3 when no window with an OpenGL 4.5 context can be
    opened (the one-line reason is printed), 130 after Ctrl-C.

    Raises
    ------
    BeamvizInputError
        A bad scene, script, size or save folder (the CLI prints it and exits 2).
    """
    _check_size(width, "--width")
    _check_size(height, "--height")
    for value, flag in ((beams_per_pass, "--beams-per-pass"), (zoom, "--zoom"),
                        (max_passes, "--max-passes"), (preview_divisor, "--preview-divisor")):
        if value is not None and value < 1:
            raise BeamvizInputError(f"{flag} must be ≥ 1, got {value}")
    save_dir = Path(save_dir)
    if not save_dir.is_dir():
        raise BeamvizInputError(f"output folder {save_dir} (--out-dir) does not exist")
    sha256 = file_sha256(Path(scene_path))
    file_scene = load_scene(scene_path)
    film = replace(file_scene.film, width=width or file_scene.film.width,
                   height=height or file_scene.film.height)
    given = {"beams_per_pass": beams_per_pass, "seed": seed}
    render = render_settings({k: v for k, v in given.items() if v is not None},
                             base=file_scene.render, source="command line")
    scene = replace(file_scene, film=film, render=render)
    events = load_script(script) if script is not None else []
    try:
        app = ViewerApp(scene, save_dir=save_dir, events=events, zoom=zoom, visible=visible,
                        max_passes=max_passes, preview_divisor=preview_divisor,
                        file_scene=file_scene, scene_sha256=sha256)
    except GpuUnavailable as err:
        print(f"beamviz: error: {err}", file=sys.stderr)
        return EXIT_NO_DISPLAY
    return app.run()
