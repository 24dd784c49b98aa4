"""The viewer's CPU worker: a thread that prepares the scene and shoots the next pass's beams
while the main thread draws the current one (double buffering).

It owns the hand-over between the two threads and nothing else; the work itself is the same
`prepare()` and `shoot_pass()` the headless renderer calls, passed in as functions.

Protocol
--------
- `restart(generation, scene)` starts a progression: the worker prepares `scene` once, then
  shoots passes 1, 2, 3, ... for it. A higher generation makes every older result stale: a
  result finished for an old generation is dropped by the worker, and one already waiting
  in the slot is discarded by `restart`.
- Two buffers: the main thread renders pass i (the front buffer, a `PassResult` it holds)
  while the worker fills pass i + 1 (the back buffer). The worker waits when the slot is
  still full, so it never runs more than one pass ahead and a camera change wastes at most
  one pass of shooting. The pass rate is therefore bounded by the slower of the two stages,
  and approaches it when both fit on the machine's cores.
- `take()` never blocks: it returns the waiting result of the current generation or None.
- An exception in the worker is re-raised by the next `take()` on the main thread. A scene
  that `prepare()` rejects as bad input (a mesh file that cannot be read) is not fatal: the
  next `take()` raises `SceneRejectedError` for that generation, and the worker waits for the
  next `restart`.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from beamviz.errors import BeamvizInputError
from beamviz.scene import model as m
from beamviz.scene.prepare import PreparedScene

PrepareFn = Callable[[m.Scene], PreparedScene]
ShootFn = Callable[[PreparedScene, int], Any]


@dataclass(frozen=True)
class PassResult:
    """One shot pass, handed from the worker to the main thread.

    generation : the progression it belongs to.
    prepared : the scene it was shot in (the same object for every pass of a generation).
    pass_index : numbered from 1 within the generation.
    shot : what `shoot_pass` returned (a `ShotPass`: beams, ledger, paths).
    shoot_seconds : wall time of the shot in the worker.
    prepare_seconds : wall time of `prepare()` (non-zero only on pass 1 of a generation).
    """

    generation: int
    prepared: PreparedScene
    pass_index: int
    shot: Any
    shoot_seconds: float
    prepare_seconds: float


class SceneRejectedError(BeamvizInputError):
    """`prepare()` rejected the scene of progression `generation`; the message is its own."""

    def __init__(self, generation: int, error: BeamvizInputError) -> None:
        super().__init__(str(error))
        self.generation = generation


class WorkerError(RuntimeError):
    """The worker thread failed; the original exception is the `__cause__`."""


class ShooterWorker:
    """The worker thread and its one-slot back buffer (see the module docstring)."""

    def __init__(self, prepare: PrepareFn, shoot: ShootFn, *,
                 notify: Callable[[], None] | None = None,
                 max_passes: int | None = None) -> None:
        self._prepare = prepare
        self._shoot = shoot
        self._notify = notify or (lambda: None)
        self._max_passes = max_passes
        self._cond = threading.Condition()
        self._generation = 0
        self._scene: m.Scene | None = None
        self._slot: PassResult | None = None
        self._error: BaseException | None = None
        self._rejected: SceneRejectedError | None = None
        self._stopping = False
        #: Last pass index the worker finished shooting for the current generation.
        self.shot_passes = 0
        #: Seconds the worker spent waiting for the slot to empty (the GPU side is slower).
        self.blocked_seconds = 0.0
        self._thread = threading.Thread(target=self._run, name="beamviz-shooter", daemon=True)
        self._thread.start()

    @property
    def generation(self) -> int:
        return self._generation

    def restart(self, generation: int, scene: m.Scene) -> None:
        """Start progression `generation` (must increase) for `scene`."""
        with self._cond:
            if generation <= self._generation:
                raise ValueError(f"generation must increase: {generation} <= {self._generation}")
            self._generation = generation
            self._scene = scene
            self._slot = None
            self.shot_passes = 0
            self._cond.notify_all()

    def take(self) -> PassResult | None:
        """The waiting pass of the current generation, or None; never blocks."""
        with self._cond:
            if self._error is not None:
                raise WorkerError(f"the shooter thread failed: {self._error}") from self._error
            if self._rejected is not None:
                rejected, self._rejected = self._rejected, None
                if rejected.generation == self._generation:
                    raise rejected
            result, self._slot = self._slot, None
            if result is not None:
                self._cond.notify_all()
            if result is not None and result.generation != self._generation:
                return None
            return result

    def wait(self, timeout: float) -> bool:
        """Block up to `timeout` seconds for a result (tests and idle waits); True if one is
        waiting."""
        with self._cond:
            return self._cond.wait_for(lambda: self._slot is not None or self._error is not None
                                       or self._rejected is not None, timeout)

    def stop(self, timeout: float = 10.0) -> None:
        """Ask the worker to finish its current step and end; join it. `notify` is never
        called once this has returned, even if the join timed out."""
        with self._cond:
            self._stopping = True
            self._cond.notify_all()
        self._thread.join(timeout)

    # -- the thread ------------------------------------------------------------------------

    def _run(self) -> None:
        prepared: PreparedScene | None = None
        prepared_generation = 0
        rejected_generation = 0  # no passes for it: wait for the next restart
        next_pass = 1
        try:
            while True:
                with self._cond:
                    t_wait = time.perf_counter()
                    self._cond.wait_for(lambda rejected=rejected_generation: self._stopping or (
                        self._scene is not None and self._slot is None
                        and self._generation != rejected
                        and (self._max_passes is None or self.shot_passes < self._max_passes)))
                    if self._stopping:
                        return
                    if prepared_generation == self._generation:
                        self.blocked_seconds += time.perf_counter() - t_wait
                    generation, scene = self._generation, self._scene
                    if generation != prepared_generation:
                        prepared, next_pass = None, 1
                    pass_index = next_pass
                prepare_seconds = 0.0
                if prepared is None:
                    t0 = time.perf_counter()
                    try:
                        prepared = self._prepare(scene)
                    except BeamvizInputError as err:
                        with self._cond:
                            rejected_generation = generation
                            if generation == self._generation:
                                self._rejected = SceneRejectedError(generation, err)
                                self._cond.notify_all()
                                self._wake_main()
                        continue
                    prepare_seconds = time.perf_counter() - t0
                    prepared_generation = generation
                t0 = time.perf_counter()
                shot = self._shoot(prepared, pass_index)
                shoot_seconds = time.perf_counter() - t0
                with self._cond:
                    if generation != self._generation:
                        continue  # a restart came in meanwhile: this pass is stale
                    self._slot = PassResult(generation, prepared, pass_index, shot,
                                            shoot_seconds, prepare_seconds)
                    self.shot_passes = pass_index
                    next_pass = pass_index + 1
                    self._cond.notify_all()
                    self._wake_main()
        except BaseException as exc:  # handed to the main thread by take()
            with self._cond:
                self._error = exc
                self._cond.notify_all()
                self._wake_main()

    def _wake_main(self) -> None:
        """Call `notify` (with the lock held), unless `stop()` has begun: after it the window
        that `notify` wakes may be gone."""
        if not self._stopping:
            self._notify()
