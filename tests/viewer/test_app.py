"""The viewer application: the same passes as the headless renderer, and the real window.

The first test needs no display: the viewer's split pass (`shoot_for_gpu` in the worker, then
`Renderer.accumulate`) must give what `Renderer.run_pass` gives. The others run
`python -m beamviz.viewer` under xvfb-run with a script (see conftest.py) and compare what
it saved with a headless render of the same view: relative RMSE < 1e-6, i.e. equal up to the
float32 rounding of the EXR.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from beamviz.output.exr import read_exr
from beamviz.output.png import tonemap
from beamviz.render import Renderer, shoot_for_pass
from beamviz.render_cpu import CpuBackend
from beamviz.scene import model as m
from beamviz.scene.load import load_scene
from beamviz.scene.prepare import prepare
from beamviz.viewer.overlay import MARGIN, PADDING
from tests.viewer.conftest import SCENE

RMSE_TOL = 1e-6


def relative_rmse(image: np.ndarray, reference: np.ndarray) -> float:
    image, reference = np.asarray(image, np.float64), np.asarray(reference, np.float64)
    return float(np.sqrt(np.mean((image - reference) ** 2) / np.mean(reference**2)))


def _small_scene() -> m.Scene:
    scene = load_scene(SCENE)
    return replace(scene, film=m.Film(24, 16), render=replace(scene.render, beams_per_pass=200))


def test_split_pass_is_run_pass() -> None:
    prepared = prepare(_small_scene())
    headless = Renderer(prepared, CpuBackend(prepared))
    viewer = Renderer(prepared, CpuBackend(prepared))
    for i in (1, 2, 3):
        expected = headless.run_pass(i)
        shot = shoot_for_pass(prepared, i, needs_points=viewer.backend.needs_points)
        image = viewer.accumulate(i, shot, shoot_seconds=0.0)
        np.testing.assert_array_equal(image, expected)
    np.testing.assert_array_equal(viewer.average.mean, headless.average.mean)
    assert viewer.last_radius == headless.last_radius
    timeless = {k: v for k, v in headless.counters.values.items() if not k.startswith("Time/")}
    assert {k: viewer.counters.values[k] for k in timeless} == timeless


def _saved_view(run) -> tuple[np.ndarray, dict, Path]:
    [exr] = run.saved()
    pixels, meta = read_exr(exr)
    view = json.loads(exr.with_suffix(".json").read_text())
    assert meta["viewer"] == "yes"
    assert int(meta["passes"]) == view["passes"]
    return pixels, view, exr.with_suffix(".json")


def test_saved_average_equals_headless_render(viewer, reference) -> None:
    run = viewer([
        {"after_pass": 3, "key": "S"},
        {"after_pass": 3, "dump": "state.json"},
        {"after_pass": 3, "quit": True},
    ])
    pixels, view, sidecar = _saved_view(run)
    assert view["passes"] == 3
    assert pixels.shape == (48, 64, 3)
    scene = load_scene(SCENE)
    assert view["camera"] == {"position": list(scene.camera.position),
                              "look_at": list(scene.camera.look_at),
                              "up": list(scene.camera.up), "fov": scene.camera.fov,
                              "lens_radius": scene.camera.lens_radius,
                              "focus_distance": scene.camera.focus_distance}
    expected = reference(sidecar)
    assert np.mean(expected) > 0  # the comparison is not between two black images
    assert relative_rmse(pixels, expected) < RMSE_TOL

    state = run.json("state.json")
    assert state["passes"] == 3 and state["generation"] == 1
    text = "\n".join(state["overlay"])
    for needle in ("pass GPU 3", "photons/pass 500", "total beams", "elapsed", "radius",
                   "alpha 0.80", "GL ", "CPU shoot", "CPU camera", "passes/s", "fps",
                   "exposure +0.00 EV", "gamma 2.20"):
        assert needle in text, f"{needle!r} missing from the overlay:\n{text}"
    assert f"total beams {state['beams_total']}" in text
    assert f"radius {state['radius']:.4g} m" in text
    for stage in ("gl", "shoot", "camera"):
        assert state["ms_per_pass"][stage] > 0
    # Measured over the same passes, the pass rate cannot beat the main thread's share.
    rates = state["per_second"]
    assert 0 < rates["passes"] <= rates["gpu_side"]


def test_camera_drag_restarts_progression_and_matches_headless(viewer, reference) -> None:
    run = viewer([
        {"after_pass": 2, "dump": "before.json"},
        {"after_pass": 2, "mouse_drag": [40, -15], "button": "left"},
        {"after_pass": 0, "dump": "after.json"},
        {"after_pass": 3, "key": "S"},
        {"after_pass": 3, "quit": True},
    ])
    before, after = run.json("before.json"), run.json("after.json")
    assert before["passes"] == 2 and before["generation"] == 1
    assert after["passes"] == 0 and after["generation"] == 2
    assert after["restart_reason"] == "camera orbit"
    assert after["radius"] == load_scene(SCENE).render.radius  # back to r_1
    assert after["camera"] != before["camera"]
    pixels, view, sidecar = _saved_view(run)
    assert view["camera"] == after["camera"] and view["passes"] == 3
    assert relative_rmse(pixels, reference(sidecar)) < RMSE_TOL


def test_settings_keys_exposure_gamma_and_saved_png(viewer, reference) -> None:
    run = viewer([
        {"after_pass": 1, "key": "E"},
        {"after_pass": 1, "key": "E"},
        {"after_pass": 1, "key": "shift+G"},
        {"after_pass": 1, "dump": "display.json"},
        {"after_pass": 1, "key": "shift+A"},
        {"after_pass": 0, "key": "B"},
        {"after_pass": 0, "dump": "settings.json"},
        {"after_pass": 2, "key": "S"},
        {"after_pass": 2, "quit": True},
    ])
    display, settings = run.json("display.json"), run.json("settings.json")
    # Exposure and gamma change the display only; α and the beams per pass restart.
    assert (display["exposure"], display["gamma"]) == (1.0, 2.1)
    assert display["generation"] == 1 and display["passes"] >= 1
    assert settings["render"]["alpha"] == 0.75 and settings["render"]["beams_per_pass"] == 1000
    assert settings["generation"] == 3 and settings["passes"] == 0
    assert "photons/pass 1000" in settings["overlay"][2]
    pixels, _, sidecar = _saved_view(run)
    assert relative_rmse(pixels, reference(sidecar)) < RMSE_TOL
    # The PNG is the window's curve: the sRGB preview of (exposed, clamped)^(2.2/gamma).
    png = np.asarray(Image.open(sidecar.with_suffix(".png")))
    shown = np.clip(pixels.astype(np.float64) * 2.0, 0, 1) ** (2.2 / 2.1)
    assert np.abs(png.astype(int) - tonemap(shown).astype(int)).max() <= 1


def test_resize_resizes_the_film_and_restarts(viewer, reference) -> None:
    run = viewer([
        {"after_pass": 1, "resize": [400, 320]},
        {"after_pass": 0, "dump": "resized.json"},
        {"after_pass": 2, "key": "S"},
        {"after_pass": 2, "quit": True},
    ])
    resized = run.json("resized.json")
    assert resized["framebuffer"] == [400, 320] and resized["zoom"] == 8
    assert resized["film"] == {"width": 50, "height": 40}
    assert resized["generation"] == 2 and resized["restart_reason"] == "resize"
    pixels, _, sidecar = _saved_view(run)
    assert pixels.shape == (40, 50, 3)
    assert relative_rmse(pixels, reference(sidecar)) < RMSE_TOL


def test_reset_key_returns_to_the_scene_camera(viewer) -> None:
    run = viewer([
        {"after_pass": 1, "scroll": 3},
        {"after_pass": 0, "key": "UP"},
        {"after_pass": 0, "mouse_drag": [10, 5], "button": "right"},
        {"after_pass": 1, "key": "R"},
        {"after_pass": 0, "dump": "reset.json"},
        {"after_pass": 0, "quit": True},
    ])
    state = run.json("reset.json")
    cam = load_scene(SCENE).camera
    assert state["camera"]["position"] == list(cam.position)
    assert state["camera"]["look_at"] == list(cam.look_at)
    # Scroll, fly and pan restart (2, 3, 4, previews); R waits for a full-resolution pass,
    # so the camera first rests (5), then R restarts (6).
    assert state["generation"] == 6 and state["restart_reason"] == "camera reset"
    assert state["preview"]


@pytest.mark.parametrize("ending", [{"close": True}, {"key": "ESCAPE"}])
def test_closing_the_window_exits_cleanly(viewer, ending) -> None:
    run = viewer([{"after_pass": 1, **ending}, {"after_pass": 1, "dump": "never.json"}])
    assert run.returncode == 0, run.output
    assert "Traceback" not in run.output, run.output
    assert not (run.save_dir / "never.json").exists(), run.output


def test_nothing_to_save_before_the_first_pass(viewer) -> None:
    run = viewer([{"key": "S"}, {"dump": "state.json"}, {"quit": True}])
    assert run.saved() == []
    assert "nothing to save yet" in run.json("state.json")["overlay"][-1]


def _text_mask(image: np.ndarray, box: tuple[int, int, int, int]) -> np.ndarray:
    """Pixels in box (left, top, right, bottom) with a channel above TEXT_LEVEL: under an
    overlay panel (62% black) the image itself stays below 255 * 0.38 = 97, so there these
    are text pixels (the glyphs' antialiased edges included)."""
    left, top, right, bottom = box
    return image[top:bottom, left:right].max(axis=2) > TEXT_LEVEL


TEXT_LEVEL = 110


def _text_rows(mask: np.ndarray) -> int:
    """Number of bands of consecutive pixel rows that hold text (lines of text)."""
    rows = mask.any(axis=1).astype(int)
    return int(np.sum(np.diff(np.concatenate([[0], rows])) == 1))


def test_overlay_screenshot_has_text(viewer) -> None:
    run = viewer([
        {"after_pass": 2, "key": "H"},
        {"after_pass": 2, "screenshot": "overlay.png"},
        {"after_pass": 2, "key": "O"},
        {"after_pass": 2, "screenshot": "bare.png"},
        {"after_pass": 2, "resize": [256, 120]},
        {"after_pass": 1, "screenshot": "small-bare.png"},
        {"after_pass": 1, "key": "O"},
        {"after_pass": 1, "screenshot": "small.png"},
        {"after_pass": 1, "quit": True},
    ])
    shot = np.asarray(Image.open(run.save_dir / "overlay.png").convert("RGB"))
    bare = np.asarray(Image.open(run.save_dir / "bare.png").convert("RGB"))
    assert shot.shape == bare.shape == (384, 512, 3)
    stats_box = (8, 8, 340, 125)  # inside the stats panel, top left: 7 lines of 17 pixels
    help_box = (8, 143, 380, 372)  # inside the help panel below it (from 141 to 372)
    stats, help_text = _text_mask(shot, stats_box), _text_mask(shot, help_box)
    assert stats.sum() > 1000 and help_text.sum() > 1000
    assert _text_rows(stats) == 7
    # 13 of the help's 15 lines fit above the bottom margin; the rest are dropped, not cut:
    # the panel ends at 141 + 13 * 17 + 2 * PADDING, and below it the window shows the image.
    assert _text_rows(help_text) == 13
    bottom = 141 + 13 * 17 + 2 * PADDING
    assert bottom <= 384 - MARGIN
    np.testing.assert_array_equal(shot[bottom:], bare[bottom:])
    assert not np.array_equal(shot[bottom - 2 * PADDING:bottom], bare[bottom - 2 * PADDING:bottom])
    # The panel darkens the image behind the text to 38% (O hides the overlay).
    left, top, right, bottom = stats_box
    behind = ~stats
    shown = shot[top:bottom, left:right][behind].astype(float)
    plain = bare[top:bottom, left:right][behind].astype(float)
    assert plain.max() > TEXT_LEVEL  # the bright cone is there, under the panel
    assert shown.mean() < 0.5 * plain.mean()

    # After a resize to a small window: five 17-pixel lines fit between the margins and
    # paddings (the long ones wrapped), in one panel from (6, 6) to at most (250, 101); the
    # help panel finds no room below it, and nothing is drawn outside the panel.
    small = np.asarray(Image.open(run.save_dir / "small.png").convert("RGB"))
    small_bare = np.asarray(Image.open(run.save_dir / "small-bare.png").convert("RGB"))
    assert small.shape == small_bare.shape == (120, 256, 3)
    rows = (120 - 2 * MARGIN - 2 * PADDING) // 17
    bottom = MARGIN + rows * 17 + 2 * PADDING
    assert (rows, bottom) == (5, 101)
    assert _text_rows(_text_mask(small, (8, 8, 248, bottom - 2))) == rows
    np.testing.assert_array_equal(small[bottom:], small_bare[bottom:])
    np.testing.assert_array_equal(small[:, 256 - MARGIN:], small_bare[:, 256 - MARGIN:])


def test_live_reload_restarts_on_an_edit_and_keeps_the_scene_on_a_broken_one(
        viewer, reference, tmp_path) -> None:
    scene = tmp_path / "scene.toml"
    text = SCENE.read_text()
    scene.write_text(text)
    (tmp_path / "broken.toml").write_text(text.replace("g = 0.3", "g = 2.0"))
    edited = text.replace("power = [60.0, 57.0, 50.0]", "power = [90.0, 30.0, 50.0]")
    assert edited != text
    (tmp_path / "edited.toml").write_text(edited)
    # Loads, but prepare() finds the mesh empty: back to the edited scene.
    (tmp_path / "empty.obj").write_text("# no faces\n")
    (tmp_path / "no_mesh.toml").write_text(
        edited + '\n[[shape]]\ntype = "mesh"\nfile = "empty.obj"\n'
        'material = { type = "diffuse", albedo = [0.5, 0.5, 0.5] }\n')
    run = viewer([
        {"after_pass": 1, "write_scene": "../broken.toml"},
        {"after_pass": 2, "dump": "broken.json"},
        {"after_pass": 2, "write_scene": "../edited.toml"},
        {"after_pass": 0, "dump": "reloaded.json"},
        {"after_pass": 2, "write_scene": "../no_mesh.toml"},
        {"after_pass": 2, "dump": "rejected.json"},
        {"after_pass": 2, "write_scene": "../broken.toml"},  # broken again: shown is edited
        {"after_pass": 2, "key": "S"},
        {"after_pass": 2, "key": "P"},
        {"after_pass": 2, "quit": True},
    ], scene=scene)
    broken, reloaded = run.json("broken.json"), run.json("reloaded.json")
    # The broken edit: the same progression goes on, its error on the overlay's second line.
    assert broken["generation"] == 1 and broken["passes"] == 2
    assert broken["reload_error"].startswith(f"{scene}: medium[0].g")
    assert "medium[0].g" in broken["overlay"][1]
    assert "the scene file was not reloaded" in run.output
    # The good edit restarts, and what is saved is the headless render of the edited file.
    assert reloaded["generation"] == 2 and reloaded["passes"] == 0
    assert reloaded["restart_reason"] == "scene file changed" and not reloaded["reload_error"]
    rejected = run.json("rejected.json")  # reload (3), rejected by prepare: edited again (4)
    assert rejected["generation"] == 4 and rejected["restart_reason"] == "scene file rejected"
    assert rejected["reload_error"].startswith(f"{scene}: shape[2].file: mesh")
    # Saved while the file held a broken edit again: the header names what was shown.
    pixels, _, sidecar = _saved_view(run)
    _, meta = read_exr(sidecar.with_suffix(".exr"))
    assert meta["scene_sha256"] == hashlib.sha256(edited.encode()).hexdigest()
    scene.write_text(edited)
    assert relative_rmse(pixels, reference(sidecar)) < RMSE_TOL
    # P: the window as PNG, with the same metadata, and the same average as EXR.
    [shot] = run.save_dir.glob("*-shot-001.png")
    picture = Image.open(shot)
    assert picture.size == (512, 384)
    assert picture.text["scene_sha256"] == meta["scene_sha256"]
    assert picture.text["passes"] == "2" and picture.text["viewer"] == "yes"
    shot_pixels, shot_meta = read_exr(shot.with_suffix(".exr"))
    np.testing.assert_array_equal(shot_pixels, pixels)
    assert shot_meta == meta


def test_no_display_is_exit_status_3_with_one_line(monkeypatch, capsys, tmp_path) -> None:
    from beamviz.viewer.app import EXIT_NO_DISPLAY, run_viewer

    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    assert run_viewer(SCENE, save_dir=tmp_path) == EXIT_NO_DISPLAY
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "DISPLAY" in err and "xvfb-run" in err


@pytest.mark.parametrize("options, message", [
    ({"width": 0}, "--width must be in"),
    ({"zoom": 0}, "--zoom must be"),
    ({"save_dir": Path("/nonexistent/folder")}, "does not exist"),
    ({"script": Path("/nonexistent/script.jsonl")}, "cannot read the script"),
])
def test_bad_options_are_input_errors(options, message, tmp_path) -> None:
    from beamviz.errors import BeamvizInputError
    from beamviz.viewer.app import run_viewer

    options.setdefault("save_dir", tmp_path)
    with pytest.raises(BeamvizInputError, match=message):
        run_viewer(SCENE, **options)
