"""The shooter worker: double buffering, stale generations dropped, errors handed over,
and passes identical to `shoot_pass` called directly."""

from __future__ import annotations

import threading
import time
from dataclasses import replace

import numpy as np
import pytest

from beamviz.errors import SceneError
from beamviz.scene import model as m
from beamviz.scene.load import load_scene
from beamviz.scene.prepare import prepare
from beamviz.shoot.shooter import shoot_pass
from beamviz.viewer.pipeline import SceneRejectedError, ShooterWorker, WorkerError
from tests.viewer.conftest import SCENE

WAIT = 10.0


def _take(worker: ShooterWorker, timeout: float = WAIT):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        result = worker.take()
        if result is not None:
            return result
        worker.wait(0.05)
    raise AssertionError("the worker delivered nothing")


class Recorder:
    """A fake prepare/shoot pair that logs calls and can hold a shot until released."""

    def __init__(self) -> None:
        self.calls: list[tuple[str, int]] = []
        self.gate = threading.Event()
        self.gate.set()
        self.lock = threading.Lock()

    def prepare(self, scene: m.Scene):
        return ("prepared", scene.render.seed)

    def shoot(self, prepared, pass_index: int):
        self.gate.wait(WAIT)
        with self.lock:
            self.calls.append((f"seed{prepared[1]}", pass_index))
        return ("shot", prepared[1], pass_index)


def _scene(seed: int) -> m.Scene:
    return m.Scene(render=m.RenderSettings(seed=seed))


def test_passes_arrive_in_order_and_the_worker_stays_one_ahead() -> None:
    rec = Recorder()
    worker = ShooterWorker(rec.prepare, rec.shoot)
    try:
        worker.restart(1, _scene(7))
        for i in range(1, 6):
            result = _take(worker)
            assert (result.generation, result.pass_index, result.shot) == (1, i, ("shot", 7, i))
            time.sleep(0.05)  # the main thread is "drawing": the worker may not run ahead
            with rec.lock:
                # Pass i is being drawn and i + 1 waits in the back buffer; nothing beyond.
                assert max(p for _, p in rec.calls) <= i + 1
        assert worker.blocked_seconds > 0
    finally:
        worker.stop()


def test_restart_drops_the_stale_pass_in_flight() -> None:
    rec = Recorder()
    worker = ShooterWorker(rec.prepare, rec.shoot)
    try:
        worker.restart(1, _scene(1))
        assert _take(worker).pass_index == 1
        rec.gate.clear()  # pass 2 of generation 1 is now stuck in the worker
        time.sleep(0.05)
        worker.restart(2, _scene(2))
        rec.gate.set()
        result = _take(worker)
        assert (result.generation, result.pass_index, result.shot[1]) == (2, 1, 2)
        assert result.prepared == ("prepared", 2)
        assert worker.take() is None or worker.take().generation == 2
    finally:
        worker.stop()


def test_restart_discards_a_waiting_result() -> None:
    rec = Recorder()
    worker = ShooterWorker(rec.prepare, rec.shoot)
    try:
        worker.restart(1, _scene(1))
        assert worker.wait(WAIT)  # pass 1 of generation 1 waits in the slot
        worker.restart(2, _scene(2))
        result = _take(worker)
        assert result.generation == 2 and result.pass_index == 1
        with pytest.raises(ValueError, match="must increase"):
            worker.restart(2, _scene(3))
    finally:
        worker.stop()


def test_max_passes_stops_the_shooting() -> None:
    rec = Recorder()
    worker = ShooterWorker(rec.prepare, rec.shoot, max_passes=2)
    try:
        worker.restart(1, _scene(1))
        assert [_take(worker).pass_index for _ in range(2)] == [1, 2]
        assert not worker.wait(0.2)
        assert worker.shot_passes == 2
    finally:
        worker.stop()


def test_a_worker_failure_reaches_the_main_thread() -> None:
    def shoot(prepared, pass_index):
        raise ZeroDivisionError("boom")

    notified = threading.Event()
    worker = ShooterWorker(lambda scene: scene, shoot, notify=notified.set)
    try:
        worker.restart(1, _scene(1))
        assert notified.wait(WAIT)
        with pytest.raises(WorkerError, match="boom") as info:
            worker.take()
        assert isinstance(info.value.__cause__, ZeroDivisionError)
    finally:
        worker.stop()


def test_worker_passes_equal_direct_shoot_pass() -> None:
    scene = load_scene(SCENE)
    scene = replace(scene, film=m.Film(16, 12), render=replace(scene.render, beams_per_pass=300))
    worker = ShooterWorker(prepare, lambda p, i: shoot_pass(p, i))
    try:
        worker.restart(1, scene)
        results = [_take(worker) for _ in range(3)]
    finally:
        worker.stop()
    direct = prepare(scene)
    for result in results:
        expected = shoot_pass(direct, result.pass_index)
        np.testing.assert_array_equal(result.shot.beams.data, expected.beams.data)
        assert result.prepared is results[0].prepared
    assert results[0].prepare_seconds > 0 and results[1].prepare_seconds == 0


def test_a_scene_prepare_rejects_is_handed_over_and_the_worker_goes_on() -> None:
    rec = Recorder()

    def prepare(scene: m.Scene):
        if scene.render.seed == 13:
            raise SceneError("scene.toml", "shape[0].file", "cannot read mesh m.obj")
        return rec.prepare(scene)

    worker = ShooterWorker(prepare, rec.shoot)
    try:
        worker.restart(1, _scene(13))
        assert worker.wait(WAIT)
        with pytest.raises(SceneRejectedError, match=r"shape\[0\]\.file") as info:
            worker.take()
        assert info.value.generation == 1
        assert worker.take() is None  # said once; no passes for it
        worker.restart(2, _scene(7))
        assert _take(worker).shot == ("shot", 7, 1)
    finally:
        worker.stop()
