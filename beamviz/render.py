"""The progressive renderer: `Renderer.run_pass(i)` shoots, evaluates and accumulates pass i.

It joins the CPU shooter with a backend that turns beams into a pass image (the CPU reference
or the GPU rasterizer); the radii (the beams' and the surface photons', each with its blur
dimension) come from the one schedule function and the displayed image is the float64
running average of the passes.
"""

from __future__ import annotations

import time
from collections import defaultdict
from collections.abc import Callable, Mapping
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from beamviz.beams import BeamBatch, PointBatch, SurfacePhotonBatch
from beamviz.plan import STAGES, plan_for
from beamviz.progressive import RunningAverage, radius_at
from beamviz.scene.camera import PinholeCamera
from beamviz.scene.prepare import PreparedScene
from beamviz.shoot.rng import STREAM_CAMERA, STREAM_LENS, pass_rng
from beamviz.shoot.shooter import EnergyLedger, ShotPass, shoot_pass

BB1D_DIMENSION = 1  # blur dimension of the GPU's Beam×Beam 1D estimate
SURFACE_DIMENSION = 2  # blur dimension of the surface photons' disc kernel (docs/theory.md §3.1)


class Backend(Protocol):
    name: str

    blur_dimension: int
    needs_points: bool
    # Seconds spent so far in each of the backend's stages, by name (summed over passes);
    # the render summary, bench and the viewer read them.
    stage_seconds: Mapping[str, float]
    shadow_maps_built: int  # deep shadow maps built so far (0 where none are)

    def render_pass(self, beams: BeamBatch, radius: float, jitter: tuple[float, float],
                    points: PointBatch | None = None, pass_index: int = 1,
                    camera: PinholeCamera | None = None, *,
                    surface_photons: SurfacePhotonBatch | None = None,
                    surface_radius: float = 0.0) -> np.ndarray: ...

    def pack_ahead(self, batches: tuple, camera: PinholeCamera) -> None:
        """Prepare a coming pass's photon batches for `camera` (called on the shooting
        thread: no GL), or nothing."""
        ...

    def close(self) -> None: ...


def make_backend(prepared: PreparedScene, backend: str, estimator: str = "bb1d") -> Backend:
    """The "gpu" (OpenGL) or "cpu" (float64 reference) backend rendering `estimator`.
    Raises ValueError when the backend cannot render it for this scene
    (`registry.check_supported`), and GpuUnavailable when no GL context can be made."""
    if backend == "cpu":
        from beamviz.render_cpu import CpuBackend

        return CpuBackend(prepared, estimator=estimator)
    if backend != "gpu":
        raise ValueError(f"backend {backend!r}: expected 'gpu' or 'cpu'")
    from beamviz.render_gpu import GpuBackend

    return GpuBackend(prepared, estimator=estimator)


def surface_radius_at(prepared: PreparedScene, pass_index: int) -> float:
    """The surface photons' kernel radius of pass i: r_{i+1}² = r_i² (i+α)/(i+1)."""
    return radius_at(pass_index, prepared.surface_radius, prepared.settings.surface_alpha,
                     SURFACE_DIMENSION)


def pass_jitter(prepared: PreparedScene, pass_index: int) -> tuple[float, float]:
    """Sub-pixel offset of pass i, in pixels in [-0.5, 0.5); zero when jitter is off."""
    if not prepared.settings.jitter:
        return (0.0, 0.0)
    dx, dy = pass_rng(prepared.settings.seed, pass_index, STREAM_CAMERA).random(2) - 0.5
    return (float(dx), float(dy))


def pass_camera(prepared: PreparedScene, pass_index: int) -> PinholeCamera:
    """The camera of pass i: the scene camera, or with a thin lens its pass's lens sample."""
    camera = prepared.camera
    if camera.lens_radius <= 0:
        return camera
    u, v = pass_rng(prepared.settings.seed, pass_index, STREAM_LENS).random(2)
    return camera.with_lens_sample(float(u), float(v))


def shoot_for_pass(prepared: PreparedScene, pass_index: int, *, needs_points: bool,
                   shoot: bool | None = None) -> ShotPass:
    """The light paths of pass i (a pure function of the scene, seed and i, safe to run on a
    worker thread), with surface photons where the plan asks for them, or an empty pass
    where the plan (or `shoot = False`) says no light path is needed."""
    plan = plan_for(prepared)
    if shoot is None:
        shoot = plan.photon_beams.on or plan.surface_photons.on
    if shoot:
        # Every point-data estimator reads points only: no beams are stored for it.
        return shoot_pass(prepared, pass_index, store_points=needs_points,
                          store_surface_photons=plan.surface_photons.on,
                          store_beams=not needs_points)
    return ShotPass(BeamBatch.empty(), EnergyLedger(), 0, PointBatch.concatenate([]))


@dataclass
class Counters:
    """Named counters in `Category/Name` form (pbrt style), printed in the summary."""

    values: dict[str, float] = field(default_factory=lambda: defaultdict(float))

    def add(self, name: str, amount: float = 1.0) -> None:
        self.values[name] += amount

    def summary(self) -> str:
        return ", ".join(f"{k}={_fmt(v)}" for k, v in sorted(self.values.items()))


def _fmt(v: float) -> str:
    return f"{int(v)}" if float(v).is_integer() else f"{v:.3g}"


class Renderer:
    """Progressive rendering of one prepared scene with one backend."""

    def __init__(self, prepared: PreparedScene, backend: Backend, *,
                 force: frozenset[str] = frozenset()) -> None:
        """`force` names plan stages to run even where the plan turns them off (to check
        that they change nothing but the time)."""
        self.prepared = prepared
        self.backend = backend
        self.plan = plan_for(prepared)
        unknown = force - set(STAGES)
        if unknown:
            raise ValueError(f"unknown stage(s) {sorted(unknown)}; stages: {', '.join(STAGES)}")
        self.shoot = (self.plan.photon_beams.on or self.plan.surface_photons.on
                      or "photon_beams" in force)
        cam = prepared.camera
        self.average = RunningAverage((cam.height, cam.width, 3))
        self.counters = Counters()
        self.last_radius = prepared.settings.radius

    def radius(self, pass_index: int) -> float:
        s = self.prepared.settings
        return radius_at(pass_index, s.radius, s.alpha, self.backend.blur_dimension)

    def surface_radius(self, pass_index: int) -> float:
        return surface_radius_at(self.prepared, pass_index)

    def run_pass(self, pass_index: int) -> np.ndarray:
        """Shoot, evaluate and accumulate pass `pass_index` (numbered from 1)."""
        return self.accumulate(pass_index, *self._timed_shot(pass_index))

    def accumulate(self, pass_index: int, shot: ShotPass, shoot_seconds: float) -> np.ndarray:
        """Evaluate pass `pass_index` from its shot (`shoot_for_pass`, possibly made on
        another thread), firewall it and add it to the running average; returns the image."""
        t1 = time.perf_counter()
        radius = self.radius(pass_index)
        image = self.backend.render_pass(shot.beams, radius,
                                         pass_jitter(self.prepared, pass_index), shot.points,
                                         pass_index, pass_camera(self.prepared, pass_index),
                                         surface_photons=shot.surface_photons,
                                         surface_radius=self.surface_radius(pass_index))
        t2 = time.perf_counter()
        finite = np.isfinite(image)
        if not finite.all():  # firewall: one NaN would poison the average forever
            self.counters.add("Firewall/non-finite pixels dropped", int((~finite).sum()))
            image = np.where(finite, image, 0.0)
        self.average.add(image)
        c = self.counters
        c.add("Shooter/light paths", shot.paths)
        c.add("Shooter/beams", len(shot.beams))
        c.add("Shooter/volume photons", len(shot.points))
        c.add("Beams/drawn", len(shot.beams))
        c.values["Deep shadow maps/built"] = self.backend.shadow_maps_built
        c.add("Surface photons/stored", len(shot.surface_photons))
        c.add("Shooter/non-finite beams dropped", shot.beams.dropped_nonfinite)
        for name, count in shot.counters.items():
            c.add(name, count)
        c.add("Time/shoot s", shoot_seconds)
        c.add(f"Time/{self.backend.name} s", t2 - t1)
        self.last_radius = radius
        return image

    def run(self, passes: int, *, time_budget: float | None = None,
            on_pass: Callable[[int], bool | None] | None = None) -> int:
        """Run passes 1..passes (continuing after those already done); stop after the pass
        that crosses `time_budget` seconds, or when `on_pass(i)` returns False. Returns the
        number of passes accumulated.

        Pass i + 1 is shot on a worker thread while the backend evaluates pass i (the ray
        engine and numpy release the GIL), so a pass costs about its slower stage; each
        shot is a pure function of (scene, seed, pass), so the image is the one that
        `run_pass` in sequence gives.
        """
        start = time.perf_counter()
        first = self.average.passes + 1
        if first > passes:
            return self.average.passes
        pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="beamviz-shoot")
        try:
            pending = pool.submit(self._timed_shot, first)
            for i in range(first, passes + 1):
                shot, seconds = pending.result()
                if i < passes:
                    pending = pool.submit(self._timed_shot, i + 1)
                self.accumulate(i, shot, seconds)
                if on_pass is not None and on_pass(i) is False:
                    break
                if time_budget is not None and time.perf_counter() - start >= time_budget:
                    break
        finally:
            # A shot made ahead for a pass that will not run is dropped without waiting.
            pool.shutdown(wait=False, cancel_futures=True)
        return self.average.passes

    def _timed_shot(self, pass_index: int) -> tuple[ShotPass, float]:
        """Shoot pass i and let the backend pack its photons for that pass's camera (both on
        the shooting thread when `run` overlaps the passes)."""
        t0 = time.perf_counter()
        shot = shoot_for_pass(self.prepared, pass_index, needs_points=self.backend.needs_points,
                              shoot=self.shoot)
        self.backend.pack_ahead((shot.beams, shot.points, shot.surface_photons),
                                pass_camera(self.prepared, pass_index))
        return shot, time.perf_counter() - t0

    @property
    def image(self) -> np.ndarray:
        return self.average.mean

    def close(self) -> None:
        self.backend.close()
