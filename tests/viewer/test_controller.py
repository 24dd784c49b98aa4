"""The controller's restart rule, key bindings, overlay text and snapshots (no window)."""

from __future__ import annotations

import itertools
from dataclasses import replace

import pytest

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


DISPLAY_ONLY = ["E", "G", "H", "F1", "O", "S"]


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
