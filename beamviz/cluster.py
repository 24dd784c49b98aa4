"""Final frames on a Ray cluster: workers render ranges of passes, the driver merges them.

Each pass is a pure function of (scene, seed, pass index) (STYLE.md rule 9), so a pass
renders the same on any machine. A worker is a Ray actor that prepares the scene once, owns
its backend (its own EGL context, or the CPU reference) and returns, per range of passes, the
float64 sum of that range's pass images: one image per range, never beams. The driver adds
the range sums in pass order in float64, so the image is the one a single process renders
with the same seed and passes (to the last bits of the float64 sum's rounding).

Ranges are handed out lowest first. A range whose worker dies goes back to the queue and runs
elsewhere; the passes merged so far stay merged. Ranges that finish beyond a missing pass wait
for it, and when the render stops first they go to the checkpoint apart from the image
("ahead"), which holds passes 1..k as one process's does. Ray is the optional `cluster` extra.
"""

from __future__ import annotations

import bisect
import logging
import os
import socket
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from beamviz.checkpoint import AheadRange
from beamviz.errors import BeamvizInputError
from beamviz.plan import plan_for
from beamviz.progressive import RunningAverage
from beamviz.render import Counters, Renderer, make_backend, surface_radius_at
from beamviz.scene import model as m
from beamviz.scene.prepare import PreparedScene, prepare

log = logging.getLogger("beamviz.cluster")

EXTRA_HINT = "pip install 'beamviz[cluster]'"
#: Ranges per worker that a fixed pass count is cut into: enough that the progress bar moves
#: and a lost worker costs little, few enough that each range's image is worth its transfer.
RANGES_PER_WORKER = 4
MAX_RANGE_PASSES = 16
#: The object store holds each worker's last range image or two; Ray's floor is 75 MiB.
MIN_OBJECT_STORE_BYTES = 100 * 2**20
#: A worker not up by then (no node has the resources it asks for) is left out.
START_TIMEOUT_S = 300.0
_WAIT_S = 0.2  # how often the driver looks at its stop conditions while ranges run


def require_ray(flag: str):
    """The `ray` module, or a one-line input error naming `flag` and the extra to install."""
    try:
        import ray
    except ImportError:
        raise BeamvizInputError(f"{flag}: needs Ray, which is not installed ({EXTRA_HINT})"
                                ) from None
    return ray


class NoWorkersLeftError(RuntimeError):
    """Every worker has died or failed to start; the passes merged so far are kept."""


@dataclass(frozen=True)
class WorkerInfo:
    host: str
    pid: int
    start_seconds: float  # import, prepare and backend creation on the worker
    error: str | None  # why the worker cannot render (no GL context), or None


@dataclass(frozen=True)
class RangeSum:
    first: int
    last: int
    total: np.ndarray  # (H, W, 3) float64 sum of the pass images first..last
    counters: dict[str, float]
    radius: float  # the beam radius of pass `last`
    seconds: float


class PassRangeWorker:
    """The body of a worker actor: one prepared scene and one backend, many pass ranges."""

    def __init__(self, scene: m.Scene, backend: str, estimator: str) -> None:
        from beamviz.gpu.context import GpuUnavailable

        t0 = time.perf_counter()
        self.renderer: Renderer | None = None
        self.error: str | None = None
        try:
            prepared = prepare(scene)
            self.renderer = Renderer(prepared, make_backend(prepared, backend, estimator))
        except GpuUnavailable as err:
            self.error = str(err)
        self.info = WorkerInfo(socket.gethostname(), os.getpid(), time.perf_counter() - t0,
                               self.error)

    def describe(self) -> WorkerInfo:
        return self.info

    def render_range(self, first: int, last: int) -> RangeSum:
        renderer = self.renderer
        assert renderer is not None, "a worker without a backend is never given passes"
        t0 = time.perf_counter()
        renderer.counters = Counters()
        # A zero sum standing for passes 1..first-1 makes `run` render first..last alone, with
        # its shoot-ahead pipelining, into a sum of just this range.
        renderer.average.restore(np.zeros_like(renderer.average.sum), first - 1)
        renderer.run(last)
        return RangeSum(first, last, renderer.average.sum, dict(renderer.counters.values),
                        renderer.last_radius, time.perf_counter() - t0)


@dataclass
class _RemoteBackend:
    """What the summary and the image metadata read of a backend the workers hold: its name,
    and its time as the merged counters book it (the workers' own stages stay with them)."""

    name: str
    counters: Counters
    shadow_maps_built: int = 0

    @property
    def stage_seconds(self) -> dict[str, float]:
        return {self.name: self.counters.values[f"Time/{self.name} s"]}


def _missing_ranges(first: int, last: int, size: int,
                    done: Sequence[tuple[int, int]]) -> list[tuple[int, int]]:
    """Passes first..last outside the sorted, disjoint spans `done` (all beyond `first`), cut
    into ranges of at most `size` passes, lowest first."""
    starts = [first, *(b + 1 for _, b in done)]
    ends = [*(a - 1 for a, _ in done), last]
    return [(a, min(a + size - 1, end)) for start, end in zip(starts, ends, strict=True)
            for a in range(start, end + 1, size)]


def _one_line(err: BaseException) -> str:
    cause = getattr(err, "cause", None)  # RayTaskError wraps the worker's own exception
    text = str(cause if isinstance(cause, BaseException) else err).strip()
    return f"{type(err).__name__}: {text.splitlines()[0] if text else 'no message'}"


class ClusterRender:
    """Progressive rendering of one scene by Ray workers, merged in pass order.

    It reads like `Renderer` to the command line: `average` (the passes merged so far),
    `image`, `counters`, `last_radius`, `run(passes, time_budget=, on_pass=)`, `close()`.
    """

    def __init__(self, scene: m.Scene, prepared: PreparedScene, *, backend: str,
                 estimator: str, workers: int | None = None, address: str | None = None,
                 range_passes: int | None = None,
                 worker_env: Sequence[Mapping[str, str]] | None = None) -> None:
        """Start (`address` None: a local Ray cluster) or join (`address`) Ray, and start the
        workers: `workers` of them, or by default one per GPU (GPU backend on a cluster with
        GPUs) or per node. `worker_env` sets environment variables per worker (which device
        each uses). Workers that cannot make their backend are reported and left out."""
        self.ray = ray = require_ray("--cluster" if address else "--workers")
        self.prepared = prepared
        self.plan = plan_for(prepared)
        cam = prepared.camera
        self.average = RunningAverage((cam.height, cam.width, 3))
        self.counters = Counters()
        self.last_radius = prepared.settings.radius
        self.backend = _RemoteBackend(backend, self.counters)
        self.range_passes = range_passes
        self._pending: list[RangeSum] = []  # finished ranges waiting for an earlier one
        self._started_ray = False
        image_bytes = self.average.sum.nbytes
        if not ray.is_initialized():
            quiet = {"include_dashboard": False, "log_to_driver": False,
                     "logging_level": logging.WARNING}
            if address is None:
                # "local": a new cluster of exactly these workers, never one that `ray start`
                # or RAY_ADDRESS left on this machine.
                store = max(MIN_OBJECT_STORE_BYTES, 4 * (workers or 1) * image_bytes)
                ray.init(address="local", num_cpus=workers, object_store_memory=store,
                         **quiet)
            else:
                ray.init(address=address, **quiet)
            self._started_ray = True
        resources = ray.cluster_resources()
        per_gpu = backend == "gpu" and resources.get("GPU", 0) >= 1
        if workers is None:
            workers = (int(resources["GPU"]) if per_gpu
                       else sum(1 for n in ray.nodes() if n.get("Alive")))
        # A dead worker stays dead (max_restarts 0): its range goes to the others instead,
        # which `run` decides, rather than Ray replaying it on a fresh process.
        placement = {"num_cpus": 0 if per_gpu else 1, "num_gpus": 1 if per_gpu else 0,
                     "max_restarts": 0, "max_task_retries": 0, "scheduling_strategy": "SPREAD"}
        actor = ray.remote(PassRangeWorker)
        envs = list(worker_env or [])
        handles = [actor.options(**placement, **({"runtime_env": {"env_vars": dict(envs[k])}}
                                                 if k < len(envs) else {}))
                   .remote(scene, backend, estimator) for k in range(workers)]
        self.workers: list = []
        self.worker_info: list[WorkerInfo] = []
        for k, handle in enumerate(handles):
            try:
                info = ray.get(handle.describe.remote(), timeout=START_TIMEOUT_S)
            except ray.exceptions.RayError as err:
                log.warning("worker %d failed to start (%s); going on without it", k + 1,
                            _one_line(err))
                continue
            if info.error is not None:
                log.warning("worker %d on %s cannot render (%s); going on without it",
                            k + 1, info.host, info.error)
                ray.kill(handle)
                continue
            self.workers.append(handle)
            self.worker_info.append(info)
            self.counters.add("Cluster/worker start s", info.start_seconds)
        self.counters.values["Cluster/workers"] = len(self.workers)
        if not self.workers:
            self.close()
            raise NoWorkersLeftError(f"no worker could start its {backend} backend ({workers} "
                                     "tried; see the lines above)")

    def surface_radius(self, pass_index: int) -> float:
        return surface_radius_at(self.prepared, pass_index)

    @property
    def image(self) -> np.ndarray:
        return self.average.mean

    @property
    def ahead(self) -> tuple[AheadRange, ...]:
        """The ranges finished beyond the first missing pass (for the checkpoint)."""
        return tuple(AheadRange(r.first, r.last, r.total, r.radius) for r in self._pending)

    def restore_ahead(self, ahead: Sequence[AheadRange]) -> None:
        """Take back the ranges a checkpoint kept ahead of its passes 1..k; they are not
        rendered again."""
        self._pending = [RangeSum(r.first, r.last, r.total, {}, r.radius, 0.0) for r in ahead]

    def run(self, passes: int, *, time_budget: float | None = None,
            on_pass: Callable[[int], bool | None] | None = None) -> int:
        """Render passes up to `passes` (after those already merged) on the workers; stop
        handing out ranges once `time_budget` seconds have passed or `on_pass(i)` returns
        False, and let the ranges in flight finish. `on_pass(i)` runs for each pass as it
        joins the merged prefix. Raises NoWorkersLeftError when no worker is left with passes
        to do. Returns the number of passes merged."""
        ray = self.ray
        start = time.perf_counter()
        first = self.average.passes + 1
        size = self.range_passes or max(1, min(
            MAX_RANGE_PASSES, -(-(passes - first + 1) // (RANGES_PER_WORKER * len(self.workers)))))
        self._pending = [r for r in self._pending if r.last <= passes]
        queue = _missing_ranges(first, passes, size, [(r.first, r.last) for r in self._pending])
        idle = list(range(len(self.workers)))
        alive = set(idle)
        in_flight: dict = {}  # object ref -> (worker slot, range)
        stopping = False
        try:
            while queue or in_flight:
                while idle and queue and not stopping:
                    slot, span = idle.pop(0), queue.pop(0)
                    in_flight[self.workers[slot].render_range.remote(*span)] = (slot, span)
                if not in_flight:
                    break
                done, _ = ray.wait(list(in_flight), num_returns=1, timeout=_WAIT_S)
                for ref in done:
                    slot, span = in_flight.pop(ref)
                    try:
                        result = ray.get(ref)
                    except ray.exceptions.RayError as err:
                        alive.discard(slot)
                        self.counters.add("Cluster/ranges re-run")
                        bisect.insort(queue, span)
                        log.warning("worker %d on %s lost passes %d-%d (%s); %d worker(s) left",
                                    slot + 1, self.worker_info[slot].host, *span,
                                    _one_line(err), len(alive))
                        continue
                    idle.append(slot)
                    if self._merge(result, on_pass) is False:
                        stopping = True
                if time_budget is not None and time.perf_counter() - start >= time_budget:
                    stopping = True
                if stopping:
                    queue.clear()
                if queue and not alive:
                    raise NoWorkersLeftError(
                        f"no worker left; passes {queue[0][0]}-{queue[-1][1]} were not rendered")
        finally:
            if self._pending:
                log.warning("passes %s finished beyond the missing pass %d: the checkpoint "
                            "keeps them, the image holds passes 1-%d",
                            ", ".join(f"{r.first}-{r.last}" for r in self._pending),
                            self.average.passes + 1, self.average.passes)
        return self.average.passes

    def _merge(self, result: RangeSum, on_pass) -> bool:
        """Add a finished range, and any it unblocks, in pass order; False if asked to stop."""
        self.counters.add("Cluster/ranges")
        self.counters.add("Cluster/bytes received", result.total.nbytes)
        for name, value in result.counters.items():
            self.counters.add(name, value)
        bisect.insort(self._pending, result, key=lambda r: r.first)
        go_on = True
        while self._pending and self._pending[0].first == self.average.passes + 1:
            ready = self._pending.pop(0)
            self.average.add(ready.total, ready.last - ready.first + 1)
            self.last_radius = ready.radius
            for i in range(ready.first, ready.last + 1):
                if on_pass is not None and on_pass(i) is False:
                    go_on = False
        return go_on

    def close(self) -> None:
        for handle in self.workers:
            self.ray.kill(handle)
        self.workers = []
        if self._started_ray:
            self.ray.shutdown()
            self._started_ray = False
