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
from concurrent.futures import ThreadPoolExecutor
from contextlib import nullcontext
from dataclasses import dataclass, field

import numpy as np

from beamviz.beams import BEAM_DTYPE, BeamBatch, PointBatch, SurfacePhotonBatch
from beamviz.scene.model import adaptive_width_range
from beamviz.scene.prepare import VACUUM, PreparedScene
from beamviz.shoot import kernels
from beamviz.shoot.differentials import DIFFERENTIAL_COLUMNS, emission_differentials
from beamviz.shoot.lights import light_probabilities, sample_emission
from beamviz.shoot.rng import STREAM_SHOOT, pass_rng
from beamviz.shoot.tracking import delta_track

log = logging.getLogger(__name__)

ROULETTE_AFTER = 3  # scattering events before Russian roulette may end a path
MAX_STEPS = 100_000  # wavefront steps per pass; only a path stuck between surfaces gets here
# Paths per range of a wavefront step. Ranges are the unit of work of the threads, and each
# has its own row of the energy ledger, so a fixed size makes the sums (and everything
# else) the same whatever the number of threads.
CHUNK = 8192
THREADS_ENV = "BEAMVIZ_SHOOTER_THREADS"


def shooter_threads() -> int:
    """Threads the shooter runs a step's ranges on: $BEAMVIZ_SHOOTER_THREADS, else one per
    CPU core. The result does not depend on it."""
    value = os.environ.get(THREADS_ENV, "")
    return max(1, int(value)) if value.strip() else max(1, os.cpu_count() or 1)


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
    """Structure of arrays for the live light paths of a wavefront; `diff` (N, 12) and
    `coherent` (N,) are their photon differentials (no rows without adaptive widths)."""

    def __init__(self, origin, direction, power, medium, diff) -> None:
        n = len(origin)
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
        """Keep the paths where `mask` is set, in order: compacted in place, so the arrays
        become views of their first rows."""
        n = kernels.compact(mask, self.pos, self.dir, self.power, self.medium, self.bounce,
                            self.path, self.initial_max, self.diff, self.coherent)
        rows = ("pos", "dir", "power", "medium", "bounce", "path", "initial_max")
        for name in (*rows, "diff", "coherent") if len(self.coherent) else rows:
            setattr(self, name, getattr(self, name)[:n])

    def __len__(self) -> int:
        return len(self.pos)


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
        for (_, lo, _), (_, n_points, n_photons) in zip(ranges, counts, strict=True):
            if n_points:
                points.append(PointBatch.build(*(col[lo:lo + n_points] for col in self.point)))
            if n_photons:
                photons.append(SurfacePhotonBatch.build(
                    *(col[lo:lo + n_photons] for col in self.photon)))


class _BeamRecords:
    """The pass's beams, written by the kernels straight into `BEAM_DTYPE` records (through
    the fields' views). A step's range [lo, hi) writes from row `size + lo` on (a path stores
    at most one beam per step); `close_gaps` then moves each range's beams down behind the
    previous range's, in range order. Rows past `size` are never read: the untouched ones
    cost no memory, so the first guess of the size can be generous."""

    def __init__(self, rows: int) -> None:
        self.records = np.empty(rows, BEAM_DTYPE)
        self.size = 0

    def step(self, n: int) -> tuple[np.ndarray, ...]:
        """Room for n more beams: the columns the kernels write, from row `size` on."""
        if self.size + n > len(self.records):
            grown = np.empty(max(2 * len(self.records), self.size + n), BEAM_DTYPE)
            grown[:self.size] = self.records[:self.size]
            self.records = grown
        rows = self.records[self.size:self.size + n]
        return tuple(rows[name] for name in BEAM_DTYPE.names)

    def close_gaps(self, ranges, counts) -> None:
        raw = self.records.view(np.uint8)
        width = BEAM_DTYPE.itemsize
        base = self.size
        for (_, lo, _), (n_beams, *_) in zip(ranges, counts, strict=True):
            if n_beams and lo:  # numpy copies overlapping rows as if through a buffer
                src, dst = (base + lo) * width, self.size * width
                raw[dst:dst + n_beams * width] = raw[src:src + n_beams * width]
            self.size += n_beams

    def data(self) -> np.ndarray:
        return self.records[:self.size]


def _book(ledger: EnergyLedger, rows: np.ndarray) -> None:
    """Add a step's ledger rows (kernels.L_*, 3) to the pass's ledger."""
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
    threads = shooter_threads() if threads is None else threads
    with ThreadPoolExecutor(threads) if threads > 1 else nullcontext() as pool:
        return _shoot(prepared, pass_index, n_paths, rng, pool, store_points,
                      store_surface_photons, store_beams)


def _shoot(prepared: PreparedScene, pass_index: int, n_paths: int, rng: np.random.Generator,
           pool: ThreadPoolExecutor | None, store_points: bool, store_surface_photons: bool,
           store_beams: bool) -> ShotPass:
    """`shoot_pass` with its generator made and its threads started (`pool`: none for
    one thread)."""
    settings = prepared.settings

    def run(fn, ranges):  # the ranges in threads; results in range order
        return list(pool.map(fn, ranges)) if pool is not None else [fn(r) for r in ranges]

    emission = sample_emission(prepared.lights, rng, n_paths, run=run)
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
    sigma_t = np.ascontiguousarray(mtab.sigma_t, float)
    sigma_s = np.ascontiguousarray(mtab.sigma_s, float)
    grey = np.ascontiguousarray(mtab.grey, bool)
    scatters = np.ascontiguousarray(mtab.scatters, bool)
    g = np.ascontiguousarray(mtab.g, float)
    heterogeneous = np.ascontiguousarray(mtab.heterogeneous, bool)
    bound_min = np.ascontiguousarray(mtab.bound_min, float)
    bound_max = np.ascontiguousarray(mtab.bound_max, float)
    stab = prepared.surfaces
    kind = np.ascontiguousarray(stab.kind, np.int64)
    albedo = np.ascontiguousarray(stab.albedo, float)
    ior = np.ascontiguousarray(stab.ior, float)
    triangle_surface = np.ascontiguousarray(prepared.triangle_surface, np.int64)
    triangle_normal = np.ascontiguousarray(prepared.triangle_normal, float)
    triangles = np.ascontiguousarray(prepared.triangles, float)
    vertex_normal = np.ascontiguousarray(prepared.vertex_normal, float)
    eps = prepared.ray_epsilon
    # What PreparedScene.medium_across reads, for kernels.cross_media.
    front_medium = np.ascontiguousarray(stab.front_medium, np.int64)
    back_medium = np.ascontiguousarray(stab.back_medium, np.int64)
    box_of = np.ascontiguousarray(stab.box_of, np.int64)
    boxes = [md.box for md in prepared.scene.media]
    has_box = np.array([box is not None for box in boxes], bool)
    box_min = np.array([box.min if box is not None else (0, 0, 0) for box in boxes],
                       float).reshape(-1, 3)
    box_max = np.array([box.max if box is not None else (0, 0, 0) for box in boxes],
                       float).reshape(-1, 3)
    # A spotlight_fog path leaves 2.6 beams; more only costs a growth.
    beams = _BeamRecords(4 * n_paths if store_beams else 0)
    out = _StepOutputs(n_paths, store_points, store_surface_photons)
    # Each step's work arrays, sized for the first (the wavefront only shrinks).
    u_rows = np.empty((n_paths, 6))
    t_rows, end_rows, d_rows = np.empty(n_paths), np.empty(n_paths), np.empty(n_paths)
    tri_rows, state_rows = np.empty(n_paths, np.int64), np.empty(n_paths, np.int64)
    leaked_rows, grid_rows, crossed_rows, to_front_rows, alive_rows = (
        np.empty(n_paths, bool) for _ in range(5))
    points: list[PointBatch] = []
    photons: list[SurfacePhotonBatch] = []
    tally: dict[str, int] = {}
    leaked_paths = 0

    def start(fn, ranges):  # the ranges in threads, started; what it returns waits for them
        if pool is None:
            for r in ranges:
                fn(r)
            return lambda: None
        futures = [pool.submit(fn, r) for r in ranges]
        return lambda: [f.result() for f in futures]

    # Without grid media no path is delta-tracked between a range's free flight and its
    # move, so the flight runs in the same range as the move.
    grid_media = bool(heterogeneous.any())

    for _ in range(MAX_STEPS):
        n = len(paths)
        if n == 0:
            break
        ranges = [(c, lo, min(lo + CHUNK, n)) for c, lo in enumerate(range(0, n, CHUNK))]
        pos, dirs, power, med = paths.pos, paths.dir, paths.power, paths.medium
        t, tri, end, d = t_rows[:n], tri_rows[:n], end_rows[:n], d_rows[:n]
        leaked, grid = leaked_rows[:n], grid_rows[:n]

        def cast(r, t=t, tri=tri, pos=pos, dirs=dirs):
            _, lo, hi = r
            t[lo:hi], tri[lo:hi] = prepared.engine.intersect(pos[lo:hi], dirs[lo:hi])

        # The casts draw no random numbers: they run while this thread draws the step's.
        casts = start(cast, ranges)
        u = rng.random(out=u_rows[:n])  # the numbers of rng.random((n, 6))
        casts()

        def flight(r, t=t, end=end, d=d, leaked=leaked, grid=grid, u=u, pos=pos, dirs=dirs,
                   med=med):
            _, lo, hi = r
            kernels.flight(lo, hi, pos, dirs, med, t, u, sigma_t, grey, heterogeneous,
                           bound_min, bound_max, eps, end, d, leaked, grid)

        if grid_media:
            run(flight, ranges)
            if grid.any():
                # In grid media the beam is short, ending at the delta-tracked collision,
                # so Tr_b / pdf = 1 (the same random stream order as ever: after u).
                d[grid] = delta_track(mtab, med[grid], pos[grid], dirs[grid], end[grid],
                                      rng, tally)
        ledger_rows = np.zeros((len(ranges), 10, 3))
        state, alive = state_rows[:n], alive_rows[:n]
        crossed, to_front = crossed_rows[:n], to_front_rows[:n]
        beam_columns = beams.step(n if store_beams else 0)

        def move(r, t=t, tri=tri, end=end, d=d, leaked=leaked, grid=grid, u=u, pos=pos,
                 dirs=dirs, power=power, med=med, state=state, crossed=crossed,
                 to_front=to_front, alive=alive, ledger_rows=ledger_rows,
                 beam_columns=beam_columns, flight=flight):
            c, lo, hi = r
            if not grid_media:
                flight(r)
            counts = kernels.medium_step(
                lo, hi, c, pos, dirs, power, med, paths.bounce, paths.path, t, tri, u,
                end, d, grid, leaked, sigma_t, sigma_s, grey, scatters, g, store_beams,
                store_points, adaptive, paths.diff, paths.coherent, settings.radius,
                width_min, width_max, state, ledger_rows, *beam_columns, *out.point)
            n_photons = kernels.surface_step(
                lo, hi, c, pos, dirs, power, paths.bounce, t, tri, u, state,
                triangle_surface, triangle_normal, triangles, vertex_normal, kind, albedo,
                ior, eps, store_surface_photons, adaptive, paths.diff, paths.coherent, crossed,
                to_front, ledger_rows, *out.photon)
            # Crossing a surface puts the path in the medium on its far side.
            kernels.cross_media(lo, hi, crossed, to_front, tri, triangle_surface, pos,
                                front_medium, back_medium, box_of, has_box, box_min,
                                box_max, med)
            kernels.roulette_step(lo, hi, c, power, paths.bounce, paths.initial_max, u,
                                  state, settings.max_bounces, ROULETTE_AFTER,
                                  ledger_rows, alive)
            return (*counts, n_photons)

        counts = run(move, ranges)
        beams.close_gaps(ranges, counts)
        out.collect(ranges, counts, points, photons)
        rows = ledger_rows.sum(axis=0)
        _book(ledger, rows[:5] + rows[5:])

        # A medium always ends at a surface inside its bounds. A path that went past
        # them first (no hit at all, or the next hit outside) has left through a crack
        # in the geometry, and its medium id is stale: its segment in the medium ended
        # at the bounds, and past them it goes on in whatever medium is there (never
        # the old one).
        cracked = np.flatnonzero(state == kernels.CRACKED)
        if len(cracked):
            leaked_paths += len(cracked)
            past = pos[cracked] + dirs[cracked] * (end[cracked, None] + eps)
            found = prepared.medium_at(past)
            pos[cracked] = past
            med[cracked] = np.where(found == med[cracked], VACUUM, found)
            if adaptive:  # moved past no surface: the widths fall back to r_1
                paths.coherent[cracked] = False
        paths.keep(alive)
    else:
        ledger.truncated += paths.power.sum(axis=0)
        log.warning("pass %d: %d light paths still bouncing after %d steps were cut",
                    pass_index, len(paths), MAX_STEPS)

    batch = BeamBatch.from_records(beams.data(), run=run)
    if batch.dropped_nonfinite:
        log.warning("pass %d: %d beams with non-finite values dropped", pass_index,
                    batch.dropped_nonfinite)
    counters = {"Shooter/paths leaked through cracks": leaked_paths,
                "Delta tracking/tentative collisions": tally.get("tentative", 0),
                "Delta tracking/paths outside their grid": tally.get("outside", 0)}
    return ShotPass(batch, ledger, n_paths, PointBatch.concatenate(points),
                    SurfacePhotonBatch.concatenate(photons or []), counters)
