"""The controller's restart rule, key bindings, overlay text and snapshots (no window)."""

from __future__ import annotations

import itertools
from dataclasses import replace

import pytest

from beamviz.scene import model as m
from beamviz.scene.load import load_scene
from beamviz.viewer.controller import (
    HELP,
    PassTiming,
    ViewerController,
    default_zoom,
    scene_with_view,
)
from tests.viewer.conftest import SCENE


class FakeClock:
    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


@pytest.fixture
def clock() -> FakeClock:
    return FakeClock()


@pytest.fixture
def controller(clock: FakeClock) -> ViewerController:
    scene = load_scene(SCENE)
    scene = replace(scene, film=replace(scene.film, width=64, height=48),
                    render=replace(scene.render, beams_per_pass=500))
    return ViewerController(scene, clock=clock)


def _book(c: ViewerController, clock: FakeClock, passes: int, dt: float = 0.05) -> None:
    for i in range(c.progress.passes + 1, c.progress.passes + passes + 1):
        clock.now += dt
        c.pass_done(i, photons=500, beams=1300, radius=0.02 / i,
                    timing=PassTiming(shoot=0.010, camera=0.005, gl=0.020, accumulate=0.001))


RESTARTING = [
    ("drag left", lambda c: c.drag(10, 0, "left")),
    ("drag ctrl", lambda c: c.drag(10, 0, "left", frozenset({"ctrl"}))),
    ("drag right", lambda c: c.drag(10, 5, "right")),
    ("drag shift", lambda c: c.drag(10, 5, "left", frozenset({"shift"}))),
    ("drag middle", lambda c: c.drag(0, 5, "middle")),
    ("scroll", lambda c: c.scroll(1.0)),
    ("fly", lambda c: c.key("UP")),
    ("strafe", lambda c: c.key("LEFT", frozenset({"shift"}))),
    ("rise", lambda c: c.key("PAGE_UP")),
    ("reset", lambda c: c.key("R")),
    ("alpha", lambda c: c.key("A")),
    ("beams", lambda c: c.key("B")),
    ("resize", lambda c: c.resize(640, 480)),
]


@pytest.mark.parametrize("name, action", RESTARTING, ids=[n for n, _ in RESTARTING])
def test_pass_changes_restart_at_pass_one(controller, clock, name, action) -> None:
    _book(controller, clock, 4)
    assert controller.progress.passes == 4
    generation = controller.generation
    action(controller)
    assert controller.generation == generation + 1
    assert controller.progress.passes == 0
    assert controller.progress.beams_total == 0
    assert f"radius {controller.base.render.radius:.4g} m" in controller.overlay_lines()[3]


DISPLAY_ONLY = ["E", "G", "H", "F1", "O", "S", "P"]


@pytest.mark.parametrize("key", DISPLAY_ONLY)
@pytest.mark.parametrize("shift", [False, True])
def test_display_keys_do_not_restart(controller, clock, key, shift) -> None:
    _book(controller, clock, 3)
    controller.key(key, frozenset({"shift"}) if shift else frozenset())
    assert controller.generation == 1 and controller.progress.passes == 3


def test_exposure_gamma_alpha_beams_steps_and_limits(controller) -> None:
    shift = frozenset({"shift"})
    controller.key("E")
    controller.key("E")
    controller.key("E", shift)
    assert controller.exposure == 0.5
    controller.key("G")
    assert controller.gamma == 2.3
    for _ in range(100):
        controller.key("G", shift)
    assert controller.gamma == 0.5
    controller.key("A")
    assert controller.alpha == 0.85
    for _ in range(10):
        controller.key("A")
    assert controller.alpha == 1.0
    generation = controller.generation
    controller.key("A")  # already at the limit: nothing changes, nothing restarts
    assert controller.generation == generation
    controller.key("B")
    assert controller.beams_per_pass == 1000
    for _ in range(20):
        controller.key("B", shift)
    assert controller.beams_per_pass == 1
    assert controller.scene().render.beams_per_pass == 1
    assert controller.scene().render.alpha == 1.0


def test_commands_and_toggles(controller) -> None:
    assert controller.key("S") == "save"
    assert controller.key("P") == "screenshot"
    assert controller.key("ESCAPE") == "quit"
    assert controller.key("Q") == "quit"
    assert controller.key("H") is None and controller.show_help
    assert controller.key("F1") is None and not controller.show_help
    controller.key("O")
    assert not controller.show_overlay
    assert controller.key("Z") is None  # unbound keys are ignored


def test_reset_returns_to_the_scene_camera(controller) -> None:
    controller.drag(30, 20, "left")
    controller.scroll(2.0)
    assert controller.scene().camera != controller.base.camera
    controller.key("R")
    assert controller.scene().camera == controller.base.camera


def test_resize_follows_the_framebuffer_divided_by_zoom(controller) -> None:
    assert controller.zoom == default_zoom(64) == 8
    assert controller.framebuffer == (512, 384)
    controller.resize(512, 384)  # the size it already has: no restart
    assert controller.generation == 1
    controller.resize(403, 322)
    assert controller.film == (50, 40)
    assert controller.scene().film.width == 50
    generation = controller.generation
    controller.resize(0, 0)  # minimised
    assert controller.film == (50, 40) and controller.generation == generation


def test_overlay_shows_the_issue_fields(controller, clock) -> None:
    controller.worker_progress(5)
    _book(controller, clock, 4, dt=0.05)
    controller.key("E")
    for _ in range(3):
        clock.now += 0.02
        controller.frame_done(0.004)
    lines = controller.overlay_lines()
    text = "\n".join(lines)
    assert "pass GPU 4  CPU 5" in lines[1]
    assert "photons/pass 500  beams/pass 1300  total beams 5200" in lines[2]
    assert "elapsed 0.26 s" in lines[3]  # 4 passes of 50 ms, then 3 frames of 20 ms
    assert "radius 0.005 m" in lines[3] and "alpha 0.80" in lines[3]
    assert "GL 20.0  CPU shoot 10.0  CPU camera 5.0  camera paths 0.0" in lines[4]
    # Pass rate (20/s from the 50 ms spacing), and what each side alone would allow.
    assert "passes/s 20.0  (GPU side 38.5, shooter 100.0)  fps 50.0" in lines[5]
    assert "exposure +0.50 EV  gamma 2.20" in lines[6]
    assert all(32 <= ord(ch) < 127 for ch in text.replace("\n", ""))


def test_help_lists_every_binding(controller) -> None:
    lines = controller.help_lines()
    assert len(lines) == len(HELP) + 1
    text = "\n".join(lines)
    for needle in ("E / shift+E", "G / shift+G", "A / shift+A", "B / shift+B", "S", "R",
                   "H, F1", "left drag", "wheel", "arrows"):
        assert needle in text
    assert all("\t" in line for line in lines[1:])


def test_snapshot_round_trips_to_the_scene_it_renders(controller) -> None:
    for action in itertools.islice(itertools.cycle([lambda c: c.drag(17, -9, "left"),
                                                    lambda c: c.key("B"),
                                                    lambda c: c.resize(300, 200)]), 3):
        action(controller)
    view = controller.snapshot()
    assert scene_with_view(controller.base, view) == controller.scene()
    assert view["generation"] == 4 and view["restarts"] == 3


class _Clock:
    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


def test_a_moving_camera_previews_at_reduced_film_then_returns_to_full():
    from beamviz.viewer.controller import REST_S

    scene = load_scene(SCENE)
    scene = replace(scene, film=replace(scene.film, width=81, height=40))
    clock = _Clock()
    c = ViewerController(scene, preview_divisor=2, clock=clock)
    assert (c.scene().film.width, c.scene().film.height) == (81, 40) and not c.preview
    c.drag(10, 0)
    assert c.preview and c.generation == 2
    assert (c.scene().film.width, c.scene().film.height) == (40, 20)
    c.pass_done(1, photons=1, beams=1, radius=0.1, timing=PassTiming(0, 0, 0, 0))
    assert c.full_passes == 0  # scripts wait for full-resolution passes only
    clock.now += 0.5 * REST_S
    c.drag(0, 5)
    clock.now += 0.9 * REST_S
    assert not c.settle() and c.preview  # the second drag restarted the rest clock
    clock.now += 0.2 * REST_S
    assert c.settle() and not c.preview
    assert c.generation == 4 and c.restart_reason == "camera at rest: full resolution"
    assert (c.scene().film.width, c.scene().film.height) == (81, 40)
    assert not c.settle()  # at rest nothing restarts again


def test_settings_restarts_are_full_resolution_and_previews_can_be_off():
    scene = load_scene(SCENE)
    c = ViewerController(scene, preview_divisor=2, clock=_Clock())
    c.drag(3, 3)
    c.key("A")  # α restarts at full resolution, at once
    assert not c.preview
    off = ViewerController(scene, preview_divisor=1, clock=_Clock())
    off.scroll(1.0)
    assert not off.preview and off.scene().film == scene.film


def test_pass_rate_never_exceeds_the_gpu_side_across_a_preview(controller, clock) -> None:
    """The rates describe the same passes of one progression: a pass's main-thread time lies
    between its finish and the previous one's, so passes/s ≤ GPU side always -- also right
    after a camera move switches from slow full-film passes to fast preview ones."""
    def book(count: int, main: float, spacing: float) -> None:
        for _ in range(count):
            clock.now += spacing
            controller.pass_done(controller.progress.passes + 1, photons=500, beams=1300,
                                 radius=0.01, timing=PassTiming(
                                     shoot=0.1 * main, camera=0.2 * main, gl=0.7 * main,
                                     accumulate=0.1 * main))
            rates = controller.rates()
            if controller.progress.passes >= 2:
                assert rates["passes"] <= rates["gpu_side"]
                assert rates["passes"] == pytest.approx(1 / spacing)
                assert rates["gpu_side"] == pytest.approx(1 / main)

    book(6, main=1.0, spacing=1.05)
    controller.drag(10, 0, "left")
    assert controller.preview and controller.rates()["passes"] is None
    assert "passes/s (preview) -  (GPU side -, shooter -)" in controller.overlay_lines()[5]
    book(4, main=0.25, spacing=0.27)
    assert "passes/s (preview) 3.7  (GPU side 4.0, shooter 40.0)" in \
        controller.overlay_lines()[5]


def test_pass_rates_count_the_last_seconds(controller, clock) -> None:
    from beamviz.viewer.controller import RATE_WINDOW_S

    _book(controller, clock, 40, dt=0.5)  # slow passes, then fast ones
    _book(controller, clock, int(RATE_WINDOW_S / 0.05) + 5, dt=0.05)
    assert controller.rates()["passes"] == pytest.approx(20.0)


def test_reload_takes_what_the_edit_changed_and_keeps_the_rest(clock) -> None:
    file_scene = load_scene(SCENE)
    controller = ViewerController(  # as --width 64 --height 48 --beams-per-pass 500 --seed 5
        replace(file_scene, film=m.Film(64, 48),
                render=replace(file_scene.render, beams_per_pass=500, seed=5)),
        file_scene=file_scene, clock=clock)
    controller.drag(30, 0, "left")
    controller.key("B")
    orbited, generation = controller.camera.to_scene(), controller.generation
    fog = replace(file_scene.media[0], sigma_s=(0.5, 0.5, 0.5))
    edited = replace(file_scene, media=(fog, *file_scene.media[1:]))
    controller.reload(edited, "sha-of-edited")
    assert controller.generation == generation + 1
    assert controller.restart_reason == "scene file changed"
    assert controller.scene().media[0].sigma_s == (0.5, 0.5, 0.5)
    assert controller.camera.to_scene() == orbited  # the edit left the camera alone
    assert controller.beams_per_pass == 1000 and controller.film == (64, 48)
    assert controller.scene().render.seed == 5
    moved = replace(edited, camera=replace(edited.camera, fov=30.0),
                    render=replace(edited.render, alpha=0.6, seed=9, max_bounces=3))
    controller.reload(moved, "sha-of-moved")
    assert controller.scene().camera == moved.camera and controller.alpha == 0.6
    assert controller.scene().render.seed == 9 and controller.scene().render.max_bounces == 3
    assert controller.beams_per_pass == 1000  # still the viewer's: the file kept its value
    # prepare() rejects it (say, a mesh file): back to the scene before the reloads, which
    # had not shown a pass yet, with the view the viewer had.
    assert controller.reload_rejected("mesh.obj: no triangles")
    assert controller.scene().media == file_scene.media and controller.scene_sha256 is None
    assert controller.camera.to_scene() == orbited and controller.alpha == 0.8
    assert controller.restart_reason == "scene file rejected"
    assert "mesh.obj: no triangles" in controller.overlay_lines()[1]
    assert not controller.reload_rejected("again")  # nothing to go back to: the start scene


def test_a_reload_that_showed_a_pass_is_not_undone(controller, clock) -> None:
    file_scene = load_scene(SCENE)
    fog = replace(file_scene.media[0], g=0.5)
    controller.reload(replace(file_scene, media=(fog,)), "sha")
    _book(controller, clock, 1)
    assert not controller.reload_rejected("late")
    assert controller.scene().media[0].g == 0.5 and controller.scene_sha256 == "sha"


def test_a_rejected_edit_keeps_the_scene_and_shows_why(controller) -> None:
    generation, scene = controller.generation, controller.scene()
    controller.reload_failed("scene.toml: medium[0].sigma_s: must be >= 0, got -1")
    assert controller.generation == generation and controller.scene() == scene
    lines = controller.overlay_lines()
    assert "medium[0].sigma_s: must be >= 0" in lines[1]  # second: a small window keeps it
    assert controller.snapshot()["reload_error"].startswith("scene.toml: medium[0]")
    controller.reload(load_scene(SCENE), None)
    assert controller.reload_error == "" and "sigma_s" not in controller.overlay_lines()[1]
