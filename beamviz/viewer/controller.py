"""The viewer's state and input rules, without any GL or window code.

`ViewerController` owns what the user can change (camera, film size, α, beams per pass,
exposure, gamma, which overlays show), the progression counter and its restart rule, the
per-stage timings, and the overlay text. Real input (viewer/window.py) and scripted input
(viewer/script.py) call the same methods, so a script exercises exactly the interactive
paths, and all of it is testable without a display.

Restart rule: anything that changes the passes themselves -- the camera, the film size, α,
the beams per pass -- increments `generation` and starts the progression again at pass 1
with the initial radius r_1. Exposure, gamma and the overlays only change how the running
average is displayed, so they never restart it.

Preview while the camera moves: a camera input starts a *preview* progression on a film
`preview_divisor` times smaller each way (as DCC viewports do), so passes keep coming while
the user drags; once no camera input has come for REST_S seconds, `settle()` restarts at
full resolution. A full-resolution progression is exactly the one a headless render of the
same view computes; previews are never saved, and scripted events count only
full-resolution passes (`full_passes`), so a script sees the same images whatever the
machine's speed.

Pass rates: `rates()` measures passes/s, and what the GPU side and the shooter alone would
allow, over the same passes -- those of the current progression that finished in the last
RATE_WINDOW_S -- so the measured rate can never exceed the GPU side's (each pass's main-thread
time lies between its finish and the one before). A restart starts the timings afresh: a
preview's small passes and the full film's are never averaged together.

Live reload: `reload()` applies what the scene file now holds and restarts;
`reload_failed()` keeps the scene shown and puts the one-line error in the overlay; and
`reload_rejected()` goes back to the scene before the reload when `prepare()` rejects the
new one (which the loader cannot know: a mesh file that cannot be read).
"""

from __future__ import annotations

import math
import time
from collections import deque
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

from beamviz.output.metadata import camera_from_record, camera_record
from beamviz.scene import model as m
from beamviz.scene.load import MAX_FILM_SIZE, render_settings
from beamviz.viewer.camera_control import ViewCamera

ORBIT_RADIANS_PER_PIXEL = 0.005
DOLLY_PER_PIXEL = 0.01  # middle drag: distance × exp(dy · DOLLY_PER_PIXEL)
DOLLY_PER_SCROLL = 0.1  # wheel: distance × exp(-offset · DOLLY_PER_SCROLL)
FAST = 5.0  # shift multiplies the fly step
EXPOSURE_STEP = 0.5  # stops (EV)
GAMMA_STEP = 0.1
GAMMA_RANGE = (0.5, 5.0)
ALPHA_STEP = 0.05
ALPHA_MIN = 0.05
BEAMS_RANGE = (1, 10_000_000)
DEFAULT_GAMMA = 2.2  # with this gamma the display is exactly the sRGB PNG preview tonemap
MIN_WINDOW_WIDTH = 512  # the default zoom makes the window at least this wide
FPS_WINDOW_S = 2.0  # the fps shown counts the frames of the last this many seconds
RATE_WINDOW_S = 5.0  # the pass rates count the passes of the last this many seconds
PREVIEW_DIVISOR = 2  # film side divisor of the preview while the camera moves (1: off)
REST_S = 0.3  # no camera input for this long: back to full resolution

#: (keys, what they do), for the help overlay and docs/viewer.md.
HELP: tuple[tuple[str, str], ...] = (
    ("left drag", "orbit around the target"),
    ("ctrl+left drag", "look around (fly mode)"),
    ("right / shift+left drag", "pan"),
    ("middle drag, wheel", "dolly"),
    ("arrows, PgUp/PgDn", "fly (shift: x5)"),
    ("R", "reset to the scene camera"),
    ("E / shift+E", f"exposure +/- {EXPOSURE_STEP} EV"),
    ("G / shift+G", f"gamma +/- {GAMMA_STEP}"),
    ("A / shift+A", f"alpha +/- {ALPHA_STEP} (restarts)"),
    ("B / shift+B", "photons per pass: double / halve (restarts)"),
    ("S", "save the average: EXR + PNG + JSON"),
    ("P", "screenshot: the window as PNG + the EXR"),
    ("O", "overlay on/off"),
    ("H, F1", "this help"),
    ("Esc, Q", "quit"),
)


#: The per-pass timings: reset by every restart, so they describe one progression's passes.
PASS_STAGES = ("shoot", "camera", "camera_paths", "gl", "accumulate", "main")


def rate(value: float | None) -> str:
    return "-" if value is None else f"{value:.1f}"


def default_zoom(width: int) -> int:
    """Integer display zoom that makes a `width`-pixel film at least MIN_WINDOW_WIDTH wide."""
    return max(1, math.ceil(MIN_WINDOW_WIDTH / max(width, 1)))


class Ema:
    """Exponential moving average (weight `alpha` on the newest sample); None until fed."""

    def __init__(self, alpha: float = 0.2) -> None:
        self.alpha = alpha
        self.value: float | None = None

    def add(self, sample: float) -> None:
        self.value = sample if self.value is None else (
            self.value + self.alpha * (sample - self.value))

    def reset(self) -> None:
        self.value = None


@dataclass
class PassTiming:
    """Where one pass's time went, in seconds (main thread unless noted)."""

    shoot: float  # CPU beam shooting, in the worker
    camera: float  # CPU camera tracing (GpuBackend stage "camera")
    gl: float  # OpenGL: upload + raster + readback (GpuBackend stages)
    accumulate: float  # firewall, running-average add, display texture upload
    prepare: float = 0.0  # scene prepare (worker), pass 1 only
    camera_paths: float = 0.0  # CPU specular camera paths (GpuBackend stage "camera paths")


@dataclass
class Progress:
    """Counters of the current progression (reset by every restart)."""

    passes: int = 0  # accumulated on the GPU side (the displayed average)
    cpu_passes: int = 0  # shot by the worker
    photons_per_pass: int = 0  # light paths of the last pass
    beams_last: int = 0  # beams stored by the last pass
    beams_total: int = 0
    radius: float = 0.0  # radius of the newest accumulated pass, m
    started: float = field(default_factory=time.perf_counter)
    dropped_pixels: int = 0
    dropped_beams: int = 0
    #: (finished at, main-thread seconds, shoot seconds) of the passes of the last
    #: RATE_WINDOW_S and at least the last two: what `ViewerController.rates` counts.
    recent: deque[tuple[float, float, float]] = field(default_factory=deque)


class ViewerController:
    """State, input handling and overlay text of the viewer (see the module docstring)."""

    def __init__(self, scene: m.Scene, *, zoom: int | None = None,
                 preview_divisor: int = PREVIEW_DIVISOR, clock=time.perf_counter,
                 file_scene: m.Scene | None = None, scene_sha256: str | None = None) -> None:
        """`scene` is what the viewer starts on: `file_scene` (what the scene file held;
        default `scene`), with the command line's film and photons; `scene_sha256` is the
        hash of the bytes it was loaded from."""
        self.base = scene
        self.file_scene = file_scene or scene
        self.scene_sha256 = scene_sha256
        # What a reload replaced, until a pass of the reloaded scene shows it prepares.
        self._before_reload: tuple | None = None
        self.clock = clock
        self.preview_divisor = max(int(preview_divisor), 1)
        self.preview = False  # the current progression is a reduced-film preview
        self.moved_at = 0.0  # clock of the last camera input
        self.zoom = zoom or default_zoom(scene.film.width)
        self.camera = ViewCamera.from_scene(scene.camera)
        self.film = (scene.film.width, scene.film.height)
        self.framebuffer = (self.film[0] * self.zoom, self.film[1] * self.zoom)
        self.alpha = scene.render.alpha
        self.beams_per_pass = scene.render.beams_per_pass
        self.exposure = 0.0
        self.gamma = DEFAULT_GAMMA
        self.show_overlay = True
        self.show_help = False
        self.generation = 1
        self.restarts = 0
        self.restart_reason = "start"
        self.progress = Progress(started=clock())
        self.ema = {name: Ema() for name in (*PASS_STAGES, "display")}
        self.prepare_seconds = 0.0
        self.frame_times: deque[float] = deque(maxlen=120)
        self.saved: list[Path] = []
        self.status = ""  # last message (saved files, limits), shown under the stats
        self.reload_error = ""  # why the scene file's last edit was not loaded
        self.window_height = self.framebuffer[1]

    # -- what the passes are computed from ---------------------------------------------------

    def scene(self) -> m.Scene:
        """The authored scene of the current progression (camera, film and settings applied)."""
        render = render_settings({"alpha": self.alpha, "beams_per_pass": self.beams_per_pass},
                                 base=self.base.render, source="viewer")
        width, height = self.film_of_progression
        return replace(self.base, camera=self.camera.to_scene(),
                       film=m.Film(width=width, height=height), render=render)

    @property
    def film_of_progression(self) -> tuple[int, int]:
        """The film the current progression renders: the full film, or the preview's."""
        if not self.preview:
            return self.film
        d = self.preview_divisor
        return (max(self.film[0] // d, 1), max(self.film[1] // d, 1))

    @property
    def full_passes(self) -> int:
        """Passes accumulated at full resolution in the current progression (0 in a preview)."""
        return 0 if self.preview else self.progress.passes

    def settle(self) -> bool:
        """Back to full resolution once the camera has rested REST_S; True if it restarted."""
        if self.preview and self.clock() - self.moved_at >= REST_S:
            self.preview = False
            self.restart("camera at rest: full resolution")
            return True
        return False

    def camera_moved(self, reason: str) -> None:
        """A camera input: restart, as a reduced-film preview where one is on."""
        self.moved_at = self.clock()
        self.restart(reason, preview=self.preview_divisor > 1)

    def restart(self, reason: str, *, preview: bool = False) -> None:
        """Start the progression again at pass 1 (with r_1); older worker results go stale."""
        self.preview = preview
        self.generation += 1
        self.restarts += 1
        self.restart_reason = reason
        self.progress = Progress(started=self.clock())
        for name in PASS_STAGES:  # the timings describe the passes of this progression
            self.ema[name].reset()

    def reload(self, scene: m.Scene, sha256: str | None) -> None:
        """The scene file now holds `scene` (loaded from bytes of hash `sha256`; it held
        `file_scene`): show it, from pass 1.

        What the edit changed wins -- the world, the camera, each render setting; what it
        left alone keeps the viewer's value (its camera, α and photons per pass, the command
        line's seed), so an edit of a medium keeps the view. The film stays the window's.
        """
        previous = self.file_scene
        if self._before_reload is None:
            self._before_reload = (self.base, self.file_scene, self.scene_sha256,
                                   replace(self.camera), self.alpha, self.beams_per_pass)
        if scene.camera != previous.camera:
            self.camera = ViewCamera.from_scene(scene.camera)
        if scene.render.alpha != previous.render.alpha:
            self.alpha = scene.render.alpha
        if scene.render.beams_per_pass != previous.render.beams_per_pass:
            self.beams_per_pass = scene.render.beams_per_pass
        kept = {f.name: getattr(self.base.render, f.name) for f in fields(scene.render)
                if getattr(scene.render, f.name) == getattr(previous.render, f.name)}
        self.base = replace(scene, film=self.base.film,
                            render=render_settings(kept, base=scene.render, source="viewer"))
        self.file_scene, self.scene_sha256 = scene, sha256
        self.reload_error = ""
        self.restart("scene file changed")

    def reload_rejected(self, message: str) -> bool:
        """`prepare()` rejected the reloaded scene: back to the one before the reload, from
        pass 1, the error on the overlay. False (nothing changed) when no reload is waiting
        for its first pass: then the rejected scene is the one the viewer started on."""
        if self._before_reload is None:
            return False
        (self.base, self.file_scene, self.scene_sha256, self.camera, self.alpha,
         self.beams_per_pass) = self._before_reload
        self._before_reload = None
        self.reload_error = message
        self.restart("scene file rejected")
        return True

    def reload_failed(self, message: str) -> None:
        """The scene file's new content was rejected: keep the scene shown, say why."""
        self.reload_error = message

    # -- input -----------------------------------------------------------------------------

    def key(self, name: str, mods: frozenset[str] = frozenset()) -> str | None:
        """Apply one key press. Returns a command for the app ("save", "screenshot",
        "quit") or None.

        `name` is an upper-case key name ("E", "F1", "UP", "PAGE_DOWN", "ESCAPE").
        """
        shift = "shift" in mods
        sign = -1.0 if shift else 1.0
        cam = self.camera
        fly = cam.step * (FAST if shift else 1.0)
        if name in ("H", "F1"):
            self.show_help = not self.show_help
        elif name == "O":
            self.show_overlay = not self.show_overlay
        elif name == "E":
            self.exposure = round(self.exposure + sign * EXPOSURE_STEP, 6)
        elif name == "G":
            self.gamma = round(min(max(self.gamma + sign * GAMMA_STEP, GAMMA_RANGE[0]),
                                   GAMMA_RANGE[1]), 6)
        elif name == "A":
            alpha = round(min(max(self.alpha + sign * ALPHA_STEP, ALPHA_MIN), 1.0), 6)
            if alpha != self.alpha:
                self.alpha = alpha
                self.restart("alpha")
        elif name == "B":
            beams = self.beams_per_pass // 2 if shift else self.beams_per_pass * 2
            beams = min(max(beams, BEAMS_RANGE[0]), BEAMS_RANGE[1])
            if beams != self.beams_per_pass:
                self.beams_per_pass = beams
                self.restart("beams per pass")
        elif name == "R":
            self.camera = ViewCamera.from_scene(self.base.camera)
            self.camera_moved("camera reset")
        elif name == "S":
            return "save"
        elif name == "P":
            return "screenshot"
        elif name in ("ESCAPE", "Q"):
            return "quit"
        elif name in ("UP", "DOWN", "LEFT", "RIGHT", "PAGE_UP", "PAGE_DOWN"):
            forward = {"UP": fly, "DOWN": -fly}.get(name, 0.0)
            right = {"RIGHT": fly, "LEFT": -fly}.get(name, 0.0)
            up = {"PAGE_UP": fly, "PAGE_DOWN": -fly}.get(name, 0.0)
            cam.fly(forward, right, up)
            self.camera_moved("camera fly")
        return None

    def drag(self, dx: float, dy: float, button: str = "left",
             mods: frozenset[str] = frozenset()) -> None:
        """A mouse drag by (dx, dy) window pixels (y down) with `button` held."""
        if dx == 0 and dy == 0:
            return
        cam = self.camera
        if button == "right" or (button == "left" and "shift" in mods):
            mpp = cam.metres_per_pixel(self.window_height)
            cam.pan(-dx * mpp, dy * mpp)  # the scene follows the mouse
            self.camera_moved("camera pan")
        elif button == "middle":
            cam.dolly(math.exp(dy * DOLLY_PER_PIXEL))
            self.camera_moved("camera dolly")
        elif "ctrl" in mods:
            cam.look(-dx * ORBIT_RADIANS_PER_PIXEL, -dy * ORBIT_RADIANS_PER_PIXEL)
            self.camera_moved("camera look")
        else:
            cam.orbit(-dx * ORBIT_RADIANS_PER_PIXEL, -dy * ORBIT_RADIANS_PER_PIXEL)
            self.camera_moved("camera orbit")

    def scroll(self, offset: float) -> None:
        if offset:
            self.camera.dolly(math.exp(-offset * DOLLY_PER_SCROLL))
            self.camera_moved("camera dolly")

    def resize(self, width: int, height: int) -> None:
        """The window framebuffer is now width × height pixels: the film follows (÷ zoom)."""
        self.framebuffer = (width, height)
        self.window_height = max(height, 1)
        if width < 1 or height < 1:
            return  # minimised: keep the film; nothing is drawn
        film = (min(max(width // self.zoom, 1), MAX_FILM_SIZE),
                min(max(height // self.zoom, 1), MAX_FILM_SIZE))
        if film != self.film:
            self.film = film
            self.restart("resize")

    # -- progress reports from the app -----------------------------------------------------

    def pass_done(self, pass_index: int, *, photons: int, beams: int, radius: float,
                  timing: PassTiming, dropped_pixels: int = 0, dropped_beams: int = 0) -> None:
        """Book pass `pass_index` (of the current generation) as accumulated."""
        p = self.progress
        now = self.clock()
        self._before_reload = None  # the scene shown prepares: a reload of it is done
        main = timing.camera + timing.camera_paths + timing.gl + timing.accumulate
        p.recent.append((now, main, timing.shoot))
        while len(p.recent) > 2 and p.recent[0][0] < now - RATE_WINDOW_S:
            p.recent.popleft()
        p.passes = pass_index
        p.photons_per_pass = photons
        p.beams_last = beams
        p.beams_total += beams
        p.radius = radius
        p.dropped_pixels += dropped_pixels
        p.dropped_beams += dropped_beams
        for name in ("shoot", "camera", "camera_paths", "gl", "accumulate"):
            self.ema[name].add(getattr(timing, name))
        self.ema["main"].add(main)
        if timing.prepare:
            self.prepare_seconds = timing.prepare

    def worker_progress(self, cpu_passes: int) -> None:
        self.progress.cpu_passes = cpu_passes

    def frame_done(self, display_seconds: float) -> None:
        self.frame_times.append(self.clock())
        self.ema["display"].add(display_seconds)

    # -- what the overlay shows --------------------------------------------------------------

    def fps(self) -> float:
        """Frames per second over the last FPS_WINDOW_S (at least the last two frames)."""
        times = [t for t in self.frame_times if t >= self.frame_times[-1] - FPS_WINDOW_S] \
            if self.frame_times else []
        if len(times) < 2:
            times = list(self.frame_times)[-2:]
        if len(times) < 2 or times[-1] <= times[0]:
            return 0.0
        return (len(times) - 1) / (times[-1] - times[0])

    def _ms(self, name: str) -> str:
        value = self.ema[name].value
        return "-" if value is None else f"{1e3 * value:.1f}"

    def rates(self) -> dict[str, float | None]:
        """Passes per second of the current progression, and the rates its GPU side (main
        thread: camera + GL + accumulate) and its shooter alone would allow, all over the
        passes it finished in the last RATE_WINDOW_S (at least the last two): the passes
        after the first of them, over the wall time from the first to the last. None until
        two passes have finished."""
        later = list(self.progress.recent)[1:]
        if not later:
            return {"passes": None, "gpu_side": None, "shooter": None}
        span = later[-1][0] - self.progress.recent[0][0]
        main = sum(r[1] for r in later)
        shoot = sum(r[2] for r in later)
        n = len(later)
        return {"passes": n / span if span > 0 else None,
                "gpu_side": n / main if main > 0 else None,
                "shooter": n / shoot if shoot > 0 else None}

    def overlay_lines(self) -> list[str]:
        """The stats overlay, one string per line (pure ASCII: the font atlas covers 32-126),
        most important first."""
        p = self.progress
        rates = self.rates()
        elapsed = self.clock() - p.started
        radius = p.radius if p.passes else self.base.render.radius  # r_1 before pass 1
        name = Path(self.base.source).stem
        preview = (f"  preview 1/{self.preview_divisor} ({self.film_of_progression[0]}x"
                   f"{self.film_of_progression[1]})" if self.preview else "")
        lines = [
            f"beamviz view {name}  film {self.film[0]}x{self.film[1]}{preview}  "
            f"zoom {self.zoom}  [H: help]",
            f"pass GPU {p.passes}  CPU {p.cpu_passes}   generation {self.generation} "
            f"({self.restart_reason})",
            f"photons/pass {self.beams_per_pass}  beams/pass {p.beams_last}  "
            f"total beams {p.beams_total}",
            f"elapsed {elapsed:.2f} s  radius {radius:.4g} m  alpha {self.alpha:.2f}",
            f"ms/pass: GL {self._ms('gl')}  CPU shoot {self._ms('shoot')}  "
            f"CPU camera {self._ms('camera')}  camera paths {self._ms('camera_paths')}  "
            f"accum {self._ms('accumulate')}",
            f"passes/s{' (preview)' if self.preview else ''} {rate(rates['passes'])}  "
            f"(GPU side {rate(rates['gpu_side'])}, shooter {rate(rates['shooter'])})  "
            f"fps {self.fps():.1f}",
            f"exposure {self.exposure:+.2f} EV  gamma {self.gamma:.2f}",
        ]
        if self.reload_error:  # second, so that a small window keeps it (compose drops lines
            # from the bottom)
            lines.insert(1, f"scene file not reloaded (showing the last good one): "
                            f"{self.reload_error}")
        if p.dropped_pixels or p.dropped_beams:
            lines.append(f"firewall: {p.dropped_pixels} pixels, {p.dropped_beams} beams dropped")
        if self.status:
            lines.append(self.status)
        return lines

    def help_lines(self) -> list[str]:
        """The help overlay: "keys<TAB>what they do" (the overlay aligns the tab)."""
        return ["keys (H or F1 hides this)"] + [f"{keys}\t{what}" for keys, what in HELP]

    def snapshot(self) -> dict[str, Any]:
        """The state as plain JSON types (script `dump`, the sidecar of a save)."""
        p = self.progress
        return {
            "scene": self.base.source,
            "generation": self.generation,
            "restarts": self.restarts,
            "restart_reason": self.restart_reason,
            "preview": self.preview,
            "passes": p.passes,
            "cpu_passes": p.cpu_passes,
            "beams_total": p.beams_total,
            "radius": p.radius if p.passes else self.base.render.radius,
            **view_of(self.scene()),
            "zoom": self.zoom,
            "framebuffer": list(self.framebuffer),
            "exposure": self.exposure,
            "gamma": self.gamma,
            "show_overlay": self.show_overlay,
            "show_help": self.show_help,
            "ms_per_pass": {name: (None if e.value is None else 1e3 * e.value)
                            for name, e in self.ema.items()},
            "per_second": self.rates(),
            "reload_error": self.reload_error,
            "fps": self.fps(),
            "overlay": self.overlay_lines(),
            "help": self.help_lines() if self.show_help else [],
            "saved": [str(path) for path in self.saved],
        }


def view_of(scene: m.Scene) -> dict[str, Any]:
    """What of `scene` a view changes -- camera, film, render settings -- as JSON types."""
    render = scene.render.to_dict()
    del render["passes"]  # the view records the passes it holds
    return {"camera": camera_record(scene.camera),
            "film": {"width": scene.film.width, "height": scene.film.height},
            "render": render}


def scene_with_view(scene: m.Scene, view: dict[str, Any]) -> m.Scene:
    """Apply a `snapshot()` (or a save's JSON sidecar) to `scene`: the camera, film and
    render settings the viewer showed, so a headless render can reproduce its image."""
    camera = camera_from_record(view["camera"])
    film = m.Film(**view["film"])
    render = render_settings(view["render"], base=scene.render, source="view")
    return replace(scene, camera=camera, film=film, render=render)
