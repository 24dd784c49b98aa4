"""Same scene and seed give the same beams and a bit-identical EXR; pass i does not depend on
which passes ran before it."""

from __future__ import annotations

import subprocess
import sys

import numpy as np

from beamviz.output.exr import read_exr
from beamviz.scene.load import load_scene
from beamviz.scene.prepare import prepare
from beamviz.shoot.shooter import MIN_RANGE, THREADS_ENV, shoot_pass, shooter_threads
from tests.scenes import fog_box


def test_pass_streams_are_independent_of_history():
    prepared = prepare(fog_box(**{"render.max_bounces": 8}))
    direct = shoot_pass(prepared, 5).beams.data
    for i in range(1, 5):
        shoot_pass(prepared, i)
    again = shoot_pass(prepared, 5).beams.data
    assert direct.tobytes() == again.tobytes()
    assert shoot_pass(prepared, 6).beams.data.tobytes() != direct.tobytes()


def test_two_renders_give_bit_identical_exr(tmp_path):
    outs = []
    for name in ("a.exr", "b.exr"):
        out = tmp_path / name
        subprocess.run([sys.executable, "-m", "beamviz.cli", "render", "scenes/spotlight_fog.toml",
                        "-o", str(out), "--width", "24", "--height", "16", "--passes", "2",
                        "--beams-per-pass", "500", "--quiet"], check=True, capture_output=True)
        outs.append(read_exr(out))
    (a, meta_a), (b, meta_b) = outs
    assert a.tobytes() == b.tobytes() and meta_a == meta_b
    assert a.shape == (16, 24, 3) and np.all(np.isfinite(a)) and a.max() > 0
    assert meta_a["seed"] == "1" and meta_a["passes"] == "2"


def test_skipping_beams_leaves_the_points_and_the_ledger_unchanged():
    """Point-data estimators shoot without storing beams; storing draws no random numbers, so
    their photons are the ones a full shot makes."""
    prepared = prepare(fog_box(**{"render.max_bounces": 4}))
    full = shoot_pass(prepared, 3, 2000, store_points=True)
    points_only = shoot_pass(prepared, 3, 2000, store_points=True, store_beams=False)
    assert len(points_only.beams) == 0 and len(full.beams) > 0
    assert points_only.points.data.tobytes() == full.points.data.tobytes()
    assert np.array_equal(points_only.ledger.accounted(), full.ledger.accounted())


def test_shooter_output_is_bit_identical_for_any_thread_count():
    # Several ranges per step (one per thread, of at least MIN_RANGE paths) and every kind of
    # event: glass, mirror and diffuse surfaces, media, grid media, points and surface
    # photons.
    for scene in ("scenes/caustic_box.toml", "scenes/smoke_shaft.toml",
                  "scenes/spotlight_fog.toml"):
        prepared = prepare(load_scene(scene))
        shots = [shoot_pass(prepared, 3, 24 * MIN_RANGE + 17, store_points=True,
                            store_surface_photons=True, threads=threads)
                 for threads in (1, 2, 3)]
        for shot in shots[1:]:
            for name in ("beams", "points", "surface_photons"):
                assert getattr(shot, name).data.tobytes() \
                    == getattr(shots[0], name).data.tobytes(), (scene, name)
            for name in ("emitted", "absorbed_medium", "absorbed_surface", "escaped",
                         "truncated", "roulette"):
                assert getattr(shot.ledger, name).tobytes() \
                    == getattr(shots[0].ledger, name).tobytes(), (scene, name)
            assert shot.counters == shots[0].counters
        assert len(shots[0].beams) + len(shots[0].surface_photons) > 0


def test_thread_count_comes_from_the_environment(monkeypatch):
    monkeypatch.setenv(THREADS_ENV, "3")
    assert shooter_threads() == 3
    monkeypatch.delenv(THREADS_ENV)
    assert shooter_threads() >= 1
