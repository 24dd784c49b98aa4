"""One pass of the photon shooter: light paths -> long photon beams (the course's
`storePhotonBeam`), vectorised over all paths of the pass as a wavefront.

Each step casts every live path to its nearest surface. Inside a scattering medium the
segment up to that surface (or the medium boundary) is stored as a long beam carrying its
start power; then a free-flight distance decides whether the photon scatters first (HG phase
sampling, weight σs/σt) or reaches the surface (diffuse, mirror, dielectric, or an invisible
boundary it crosses). Russian roulette ends low-power paths; `max_bounces` caps the number of
scattering events. Every change of power is booked in an `EnergyLedger`, so a pass's emitted
flux equals what it absorbed, lost and let escape.

Surface photons (the course's storeSurfacePhoton), when asked for, keep the flux arriving at
a diffuse hit, but only where direct lighting cannot see it. The direct term
(estimators/surface_direct.py, and its GPU twin) sends shadow rays that cross NULL
boundaries with the media's transmittance and stop at every diffuse, mirror or dielectric
surface; so a photon whose path so far had no scattering event (it left the light and
crossed only NULL boundaries, uncollided: `bounce == 0`) is already in the direct term and is
not stored, and every other diffuse hit (after a medium collision, a diffuse bounce, a
mirror or a dielectric: `bounce >= 1`) is stored. Light via mirrors and glass (caustics)
thus comes from photons only, and nothing is counted twice.

With adaptive beam widths (render.beam_width = "adaptive") every path also carries its
photon differentials from emission on (shoot/differentials.py), and each beam records its
widths at its two ends (`BEAM_DTYPE` "width"); with fixed ones every beam records r_1. The
differentials draw no random numbers, so the beams are the same either way but for that
field.
"""

from __future__ import annotations

import logging
import os
import threading
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import numpy as np

from beamviz.beams import BEAM_DTYPE, BeamBatch, PointBatch, SurfacePhotonBatch
from beamviz.scene.model import adaptive_width_range
from beamviz.scene.prepare import VACUUM, PreparedScene
from beamviz.shoot import kernels
from beamviz.shoot.differentials import DIFFERENTIAL_COLUMNS, emission_differentials
from beamviz.shoot.lights import light_probabilities, sample_emission
from beamviz.shoot.rng import STREAM_PATHS, STREAM_SHOOT, pass_key, pass_rng

log = logging.getLogger(__name__)

ROULETTE_AFTER = 3  # scattering events before Russian roulette may end a path
MAX_STEPS = 100_000  # wavefront steps per pass; only a path stuck between surfaces gets here
# A step's paths are cut into one range per thread, each a whole number of the ledger's
# blocks (kernels.LEDGER_BLOCK paths, each block its own row of the energy ledger), so the
# sums, and everything else, are the same whatever the number of threads. A range is at
# least MIN_RANGE paths: handing a range to another thread costs about what a few hundred
# paths' work does.
MIN_RANGE = 1024
# The ranges handed to the pool are a little shorter than this thread's (the last): their
# threads start 50-150 µs after it (a wake-up, on the 2-core VM of BENCHMARKS.md), and 6 %
# shorter they end at about the same time (10⁴ paths on 2 threads: 6.40 against 6.51 ms a
# pass, means of six rounds of best-of-15).
POOL_SHARE = 0.94
THREADS_ENV = "BEAMVIZ_SHOOTER_THREADS"


def shooter_threads() -> int:
    """Threads the shooter runs a step's ranges on: $BEAMVIZ_SHOOTER_THREADS, else one per
    CPU core. The result does not depend on it."""
    value = os.environ.get(THREADS_ENV, "")
    return max(1, int(value)) if value.strip() else max(1, os.cpu_count() or 1)


_pools: dict[int, ThreadPoolExecutor] = {}
_pools_lock = threading.Lock()


def _pool(workers: int) -> ThreadPoolExecutor:
    """The process's pool of `workers` threads, started on first use and kept: a pass at
    10⁴ paths takes about 10 ms, and starting threads for each would cost a tenth of it."""
    with _pools_lock:
        if workers not in _pools:
            _pools[workers] = ThreadPoolExecutor(workers, thread_name_prefix="beamviz-shooter")
        return _pools[workers]


def _ranges(n: int, threads: int) -> list[tuple[int, int]]:
    """The ranges [lo, hi) a step of n paths is cut into: up to `threads`, of about
    MIN_RANGE paths or more (the last, this thread's, 1 / POOL_SHARE times the others),
    starting at multiples of kernels.LEDGER_BLOCK."""
    blocks = -(-n // kernels.LEDGER_BLOCK)
    parts = max(1, min(threads, n // MIN_RANGE, blocks))
    if parts == 1:
        return [(0, n)]
    cuts = [int(blocks * k * POOL_SHARE / parts) * kernels.LEDGER_BLOCK for k in range(parts)]
    return list(zip(cuts, [*cuts[1:], n], strict=True))


class _Team:
    """This thread and `pool`'s (none for one thread) run the ranges of a step."""

    def __init__(self, pool: ThreadPoolExecutor | None) -> None:
        self.pool = pool

    def run(self, fn, ranges) -> list:
        """fn on every range, each in its own thread (the last in this one); the results
        in range order."""
        if self.pool is None or len(ranges) <= 1:
            return [fn(r) for r in ranges]
        futures = [self.pool.submit(fn, r) for r in ranges[:-1]]
        last = fn(ranges[-1])
        return [f.result() for f in futures] + [last]


@dataclass
class EnergyLedger:
    """Where a pass's emitted flux went, per channel (W). Roulette books the net power that
    Russian roulette removed (killed minus the survivors' boost): zero on average. Surface
    absorption is the net power a bounce removed: a diffuse bounce off a smooth surface can
    add a little (the shading-normal ratios, docs/estimators.md)."""

    emitted: np.ndarray = field(default_factory=lambda: np.zeros(3))
    absorbed_medium: np.ndarray = field(default_factory=lambda: np.zeros(3))
    absorbed_surface: np.ndarray = field(default_factory=lambda: np.zeros(3))
    escaped: np.ndarray = field(default_factory=lambda: np.zeros(3))
    truncated: np.ndarray = field(default_factory=lambda: np.zeros(3))
    roulette: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def accounted(self) -> np.ndarray:
        return (self.absorbed_medium + self.absorbed_surface + self.escaped + self.truncated
                + self.roulette)


@dataclass(frozen=True)
class ShotPass:
    """The shooter's output for one pass (`points` and `surface_photons` are empty unless
    asked for)."""

    beams: BeamBatch
    ledger: EnergyLedger
    paths: int
    points: PointBatch
    surface_photons: SurfacePhotonBatch = field(default_factory=SurfacePhotonBatch.empty)
    counters: dict[str, int] = field(default_factory=dict)  # "Category/Name": count


class _Paths:
    """Structure of arrays for the light paths of a wavefront: the live ones are its first
    `n` rows. `diff` (N, 12) and `coherent` (N,) are their photon differentials (no rows
    without adaptive widths)."""

    def __init__(self, origin, direction, power, medium, diff) -> None:
        n = len(origin)
        self.n = n
        self.diff = diff
        self.coherent = np.ones(len(diff), bool)
        self.pos = origin
        self.dir = direction
        self.power = power
        self.medium = medium
        self.bounce = np.zeros(n, np.int64)
        self.path = np.arange(n)
        # power.max(axis=1), the same maximum ufunc in the same order; numpy reduces a
        # 3-long axis 7× slower than it takes the maximum of three columns.
        self.initial_max = np.maximum(np.maximum(power[:, 0], power[:, 1]), power[:, 2])

    def keep(self, mask: np.ndarray) -> None:
        """Keep the live paths where `mask` (n,) is set, in order: compacted in place, to
        the first rows."""
        self.n = kernels.compact(mask, self.pos, self.dir, self.power, self.medium,
                                 self.bounce, self.path, self.initial_max, self.diff,
                                 self.coherent)

    def __len__(self) -> int:
        return self.n


class _StepOutputs:
    """A step's points and surface photons: a path stores at most one of each per step, so
    the range [lo, hi) writes its records from row lo on, and `collect` keeps each range's
    rows in range order. Sized for the first step: the wavefront only shrinks."""

    def __init__(self, n: int, store_points: bool, store_photons: bool) -> None:
        def columns(rows, kinds):  # "v": (rows, 3) float, "i": (rows,) int
            return tuple(np.empty((rows, 3)) if k == "v" else np.empty(rows, np.int64)
                         for k in kinds)

        # In PointBatch.build's and SurfacePhotonBatch.build's order (they copy the rows).
        self.point = columns(n if store_points else 0, "vvvii")
        self.photon = columns(n if store_photons else 0, "vvvvii")

    def collect(self, ranges, counts, points: list, photons: list) -> None:
        for (lo, _), (_, n_points, n_photons, *_) in zip(ranges, counts, strict=True):
            if n_points:
                points.append(PointBatch.build(*(col[lo:lo + n_points] for col in self.point)))
            if n_photons:
                photons.append(SurfacePhotonBatch.build(
                    *(col[lo:lo + n_photons] for col in self.photon)))


class _BeamRecords:
    """The pass's beams, written by the kernels straight into `BEAM_DTYPE` records (through
    the fields' views, `columns`). A step's range [lo, hi) writes from row `size + lo` on (a
    path stores at most one beam per step); `close_gaps` then moves each range's beams down
    behind the previous range's, in range order. Rows past `size` are never read: the
    untouched ones cost no memory, so the first guess of the size can be generous."""

    def __init__(self, rows: int) -> None:
        self._use(np.empty(rows, BEAM_DTYPE))
        self.size = 0

    def _use(self, records: np.ndarray) -> None:
        self.records = records
        self.raw = records.view(np.uint8)
        self.columns = tuple(records[name] for name in BEAM_DTYPE.names)

    def reserve(self, n: int) -> int:
        """Room for n more beams in `columns`, from the row it returns (`size`) on."""
        if self.size + n > len(self.records):
            grown = np.empty(max(2 * len(self.records), self.size + n), BEAM_DTYPE)
            grown[:self.size] = self.records[:self.size]
            self._use(grown)
        return self.size

    def close_gaps(self, ranges, counts) -> None:
        raw = self.raw
        width = BEAM_DTYPE.itemsize
        base = self.size
        for (lo, _), (n_beams, *_) in zip(ranges, counts, strict=True):
            if n_beams and lo:  # numpy copies overlapping rows as if through a buffer
                src, dst = (base + lo) * width, self.size * width
                raw[dst:dst + n_beams * width] = raw[src:src + n_beams * width]
            self.size += n_beams

    def data(self) -> np.ndarray:
        return self.records[:self.size]


class _LedgerBlocks:
    """The pass's energy-ledger blocks: each step takes its (blocks, 10, 3) rows, zeroed, in
    turn from one array (kernels.L_* and their rounding errors: kernels._book), and the
    pass's ledger gets their sum once, at the end (`book`)."""

    def __init__(self, rows: int) -> None:
        self.rows = np.zeros((rows, 10, 3))
        self.size = 0

    def take(self, n: int) -> np.ndarray:
        if self.size + n > len(self.rows):
            grown = np.zeros((max(2 * len(self.rows), self.size + n), 10, 3))
            grown[:self.size] = self.rows[:self.size]
            self.rows = grown
        self.size += n
        return self.rows[self.size - n:self.size]

    def book(self, ledger: EnergyLedger) -> None:
        sums = self.rows[:self.size].sum(axis=0)
        rows = sums[:5] + sums[5:]
        ledger.absorbed_medium += rows[kernels.L_MEDIUM]
        ledger.absorbed_surface += rows[kernels.L_SURFACE]
        ledger.escaped += rows[kernels.L_ESCAPED]
        ledger.truncated += rows[kernels.L_TRUNCATED]
        ledger.roulette += rows[kernels.L_ROULETTE]


def shoot_pass(prepared: PreparedScene, pass_index: int, n_paths: int | None = None, *,
               store_points: bool = False, store_surface_photons: bool = False,
               store_beams: bool = True, threads: int | None = None) -> ShotPass:
    """Trace `n_paths` light paths (default: the scene's beams_per_pass) for pass `pass_index`.

    The random stream depends only on (seed, pass_index), so the same pass always gives the
    same beams (and the same points and surface photons: storing them draws no random
    numbers). `store_points` also keeps a volume photon at every medium collision;
    `store_surface_photons` a surface photon at every diffuse hit after a scattering event
    (see the module docstring); `store_beams = False` skips the beams (for estimators that
    read photon points only). `threads` (default `shooter_threads()`) changes the speed only:
    the output is bit-identical for any number of threads.
    """
    settings = prepared.settings
    n_paths = settings.beams_per_pass if n_paths is None else n_paths
    rng = pass_rng(settings.seed, pass_index, STREAM_SHOOT)
    threads = max(1, shooter_threads() if threads is None else threads)
    team = _Team(_pool(threads - 1) if threads > 1 else None)
    return _shoot(prepared, pass_index, n_paths, rng, team, threads, store_points,
                  store_surface_photons, store_beams)


def _shoot(prepared: PreparedScene, pass_index: int, n_paths: int, rng: np.random.Generator,
           team: _Team, threads: int, store_points: bool, store_surface_photons: bool,
           store_beams: bool) -> ShotPass:
    """`shoot_pass` with its generator made and its threads (`team`) found."""
    settings = prepared.settings
    emission = sample_emission(prepared.lights, rng, n_paths, run=team.run,
                               ranges=_ranges(n_paths, threads))
    # Per channel, pairwise (a sum down axis 0 of an (N, 3) array would be a running one,
    # 1e-12 off at 10⁵ paths: more than the ledger's own compensated sums).
    ledger = EnergyLedger(emitted=np.ascontiguousarray(emission.power.T).sum(axis=1))
    adaptive = settings.beam_width == "adaptive" and store_beams
    diff = (emission_differentials(prepared.lights, light_probabilities(prepared.lights),
                                   emission.light, emission.direction)
            if adaptive else np.zeros((0, DIFFERENTIAL_COLUMNS)))
    width_min, width_max = adaptive_width_range(settings)
    paths = _Paths(emission.origin, emission.direction, emission.power, emission.medium, diff)
    mtab = prepared.media
    stab = prepared.surfaces
    boxes = [md.box for md in prepared.scene.media]
    eps = prepared.ray_epsilon
    voxels, grid_offsets, grid_shapes = mtab.grid_voxels
    # What kernels.step reads of the scene, in its order (the media, their grids, the
    # surfaces, and what PreparedScene.medium_across reads).
    scene = (
        np.ascontiguousarray(mtab.sigma_t, float), np.ascontiguousarray(mtab.sigma_s, float),
        np.ascontiguousarray(mtab.grey, bool), np.ascontiguousarray(mtab.scatters, bool),
        np.ascontiguousarray(mtab.g, float), np.ascontiguousarray(mtab.heterogeneous, bool),
        np.ascontiguousarray(mtab.bound_min, float), np.ascontiguousarray(mtab.bound_max, float),
        np.ascontiguousarray(mtab.majorant, float), voxels, grid_offsets, grid_shapes,
        np.ascontiguousarray(mtab.grid_min, float), np.ascontiguousarray(mtab.grid_max, float),
        np.ascontiguousarray(prepared.triangle_surface, np.int64),
        np.ascontiguousarray(prepared.triangle_normal, float),
        np.ascontiguousarray(prepared.triangles, float),
        np.ascontiguousarray(prepared.vertex_normal, float),
        np.ascontiguousarray(stab.kind, np.int64), np.ascontiguousarray(stab.albedo, float),
        np.ascontiguousarray(stab.ior, float),
        np.ascontiguousarray(stab.front_medium, np.int64),
        np.ascontiguousarray(stab.back_medium, np.int64),
        np.ascontiguousarray(stab.box_of, np.int64),
        np.array([box is not None for box in boxes], bool),
        np.array([box.min if box is not None else (0, 0, 0) for box in boxes],
                 float).reshape(-1, 3),
        np.array([box.max if box is not None else (0, 0, 0) for box in boxes],
                 float).reshape(-1, 3),
        eps, store_beams, store_points, store_surface_photons, adaptive, settings.radius,
        width_min, width_max, settings.max_bounces, ROULETTE_AFTER)
    # A spotlight_fog path leaves 2.6 beams; more only costs a growth.
    beams = _BeamRecords(4 * n_paths if store_beams else 0)
    out = _StepOutputs(n_paths, store_points, store_surface_photons)
    # Each step's work arrays, sized for the first (the wavefront only shrinks).
    t, end, alive = np.empty(n_paths), np.empty(n_paths), np.empty(n_paths, bool)
    tri, state = np.empty(n_paths, np.int64), np.empty(n_paths, np.int64)
    # What kernels.step reads and writes of the paths, in its order.
    rows = (paths.pos, paths.dir, paths.power, paths.medium, paths.bounce, paths.path,
            paths.initial_max, paths.diff, paths.coherent, t, tri, end, state, alive)
    points: list[PointBatch] = []
    # A pass at 10⁴ paths takes 3.7 times the first step's blocks over all its steps.
    ledger_blocks = _LedgerBlocks(4 * -(-n_paths // kernels.LEDGER_BLOCK))
    photons: list[SurfacePhotonBatch] = []
    leaked_paths = dropped_nonfinite = dropped_empty = tentative = outside = 0
    path_key = np.uint64(pass_key(settings.seed, pass_index, STREAM_PATHS))
    engine = prepared.engine
    pos, dirs, med = paths.pos, paths.dir, paths.medium

    for step_index in range(MAX_STEPS):
        n = paths.n
        if n == 0:
            break
        ranges = _ranges(n, threads)
        ledger_rows = ledger_blocks.take(-(-n // kernels.LEDGER_BLOCK))
        beam_row = beams.reserve(n if store_beams else 0)

        def cast_and_step(r, step_index=step_index, ledger_rows=ledger_rows,
                          beam_row=beam_row):
            lo, hi = r
            t[lo:hi], tri[lo:hi] = engine.intersect(pos[lo:hi], dirs[lo:hi])
            return kernels.step(lo, hi, step_index, path_key, *rows, *scene, ledger_rows,
                                beam_row, *beams.columns, *out.point, *out.photon)

        counts = team.run(cast_and_step, ranges)
        beams.close_gaps(ranges, counts)
        out.collect(ranges, counts, points, photons)
        *_, cracked_count, nonfinite, empty, drawn, missed = map(sum, zip(*counts, strict=True))
        dropped_nonfinite += nonfinite
        dropped_empty += empty
        tentative += drawn
        outside += missed

        # A medium always ends at a surface inside its bounds. A path that went past
        # them first (no hit at all, or the next hit outside) has left through a crack
        # in the geometry, and its medium id is stale: its segment in the medium ended
        # at the bounds, and past them it goes on in whatever medium is there (never
        # the old one).
        if cracked_count:
            cracked = np.flatnonzero(state[:n] == kernels.CRACKED)
            leaked_paths += len(cracked)
            past = pos[cracked] + dirs[cracked] * (end[cracked, None] + eps)
            found = prepared.medium_at(past)
            pos[cracked] = past
            med[cracked] = np.where(found == med[cracked], VACUUM, found)
            if adaptive:  # moved past no surface: the widths fall back to r_1
                paths.coherent[cracked] = False
        paths.keep(alive[:n])
    else:
        ledger.truncated += paths.power[:paths.n].sum(axis=0)
        log.warning("pass %d: %d light paths still bouncing after %d steps were cut",
                    pass_index, paths.n, MAX_STEPS)
    ledger_blocks.book(ledger)

    # The kernels applied the firewall to each beam as they wrote it.
    batch = BeamBatch(beams.data(), dropped_nonfinite, dropped_empty)
    if batch.dropped_nonfinite:
        log.warning("pass %d: %d beams with non-finite values dropped", pass_index,
                    batch.dropped_nonfinite)
    counters = {"Shooter/paths leaked through cracks": leaked_paths,
                "Delta tracking/tentative collisions": tentative,
                "Delta tracking/paths outside their grid": outside}
    return ShotPass(batch, ledger, n_paths, PointBatch.concatenate(points),
                    SurfacePhotonBatch.concatenate(photons or []), counters)
