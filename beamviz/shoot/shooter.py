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
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np

from beamviz.beams import BeamBatch, PointBatch, SurfacePhotonBatch
from beamviz.hetero.tracking import delta_track
from beamviz.raycast import MISS
from beamviz.scene.prepare import DIELECTRIC, DIFFUSE, MIRROR, NULL, VACUUM, PreparedScene
from beamviz.shoot import media as free_flight
from beamviz.shoot.lights import sample_emission
from beamviz.shoot.phase import hg_sample
from beamviz.shoot.rng import STREAM_SHOOT, pass_rng
from beamviz.shoot.surfaces import facing, reflect, sample_dielectric, sample_diffuse

log = logging.getLogger(__name__)

ROULETTE_AFTER = 3  # scattering events before Russian roulette may end a path
MAX_STEPS = 100_000  # wavefront steps per pass; only a path stuck between surfaces gets here


@dataclass
class EnergyLedger:
    """Where a pass's emitted flux went, per channel (W). Roulette books the net power that
    Russian roulette removed (killed minus the survivors' boost): zero on average."""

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
    """Structure of arrays for the live light paths of a wavefront."""

    def __init__(self, origin, direction, power, medium) -> None:
        n = len(origin)
        self.pos = origin
        self.dir = direction
        self.power = power
        self.medium = medium
        self.bounce = np.zeros(n, np.int64)
        self.path = np.arange(n)
        self.initial_max = power.max(axis=1)

    def keep(self, mask: np.ndarray) -> None:
        for name in ("pos", "dir", "power", "medium", "bounce", "path", "initial_max"):
            setattr(self, name, getattr(self, name)[mask])

    def __len__(self) -> int:
        return len(self.pos)


def shoot_pass(prepared: PreparedScene, pass_index: int, n_paths: int | None = None, *,
               store_points: bool = False, store_surface_photons: bool = False,
               store_beams: bool = True) -> ShotPass:
    """Trace `n_paths` light paths (default: the scene's beams_per_pass) for pass `pass_index`.

    The random stream depends only on (seed, pass_index), so the same pass always gives the
    same beams (and the same points and surface photons: storing them draws no random
    numbers). `store_points` also keeps a volume photon at every medium collision;
    `store_surface_photons` a surface photon at every diffuse hit after a scattering event
    (see the module docstring); `store_beams = False` skips the beams (for estimators that
    read photon points only).
    """
    settings = prepared.settings
    n_paths = settings.beams_per_pass if n_paths is None else n_paths
    rng = pass_rng(settings.seed, pass_index, STREAM_SHOOT)
    emission = sample_emission(prepared.lights, rng, n_paths)
    ledger = EnergyLedger(emitted=emission.power.sum(axis=0))
    paths = _Paths(emission.origin, emission.direction, emission.power, emission.medium)
    mtab = prepared.media
    sigma_t = np.concatenate([mtab.sigma_t, np.zeros((1, 3))])  # row -1: vacuum
    sigma_s = np.concatenate([mtab.sigma_s, np.zeros((1, 3))])
    grey = np.concatenate([mtab.grey, [True]])
    scatters = np.concatenate([mtab.scatters, [False]])
    g = np.concatenate([mtab.g, [0.0]])
    heterogeneous = np.concatenate([mtab.heterogeneous, [False]])
    eps = prepared.ray_epsilon
    beams: list[BeamBatch] = []
    points: list[PointBatch] = []
    photons: list[SurfacePhotonBatch] | None = [] if store_surface_photons else None
    tally: dict[str, int] = {}
    leaked_paths = 0

    for _ in range(MAX_STEPS):
        if len(paths) == 0:
            break
        t, tri = prepared.engine.intersect(paths.pos, paths.dir)
        med = paths.medium
        in_medium = med != VACUUM
        # A medium always ends at a surface inside its bounds. A path that would go past
        # them first (no hit at all, or the next hit outside) has left through a crack in
        # the geometry, and its medium id is stale: its segment in the medium ends at the
        # bounds, and past them it goes on in whatever medium is there.
        bound = np.full(len(paths), np.inf)
        bound[in_medium] = free_flight.box_exit(
            mtab.bound_min[med[in_medium]], mtab.bound_max[med[in_medium]],
            paths.pos[in_medium], paths.dir[in_medium], slack=eps)
        leaked = in_medium & (bound < t)
        end = np.where(leaked, bound, t)
        u = rng.random((len(paths), 6))
        d = np.full(len(paths), np.inf)
        uniform = in_medium & ~heterogeneous[med]
        d[uniform] = free_flight.sample_free_flight(sigma_t[med[uniform]], grey[med[uniform]],
                                                    u[uniform, 0], u[uniform, 1])
        grid = in_medium & heterogeneous[med]
        if grid.any():
            d[grid] = delta_track(mtab, med[grid], paths.pos[grid], paths.dir[grid], end[grid],
                                  rng, tally)
        # Long beams run to the surface (the estimator applies Tr_b); in grid media the beam
        # is short, ending at the delta-tracked collision, so Tr_b / pdf = 1.
        length = np.where(grid, np.minimum(d, end), end)
        store = in_medium & scatters[med] & (length > 0) & store_beams
        beams.append(BeamBatch.build(paths.pos[store], paths.dir[store], length[store],
                                     paths.power[store], med[store], paths.bounce[store],
                                     paths.path[store]))
        collide = in_medium & (d < end)
        through = in_medium & ~collide
        cracked = leaked & ~collide
        leaked_paths += int(cracked.sum())

        # Medium passage without collision: Tr / P(no collision) (1 in grey media).
        old = paths.power[through]
        paths.power[through] = old * free_flight.pass_through_weight(
            sigma_t[med[through]], grey[med[through]], end[through])
        ledger.absorbed_medium += (old - paths.power[through]).sum(axis=0)
        if cracked.any():  # on past the bounds, in the medium found there (never the old one)
            past = paths.pos[cracked] + paths.dir[cracked] * (end[cracked, None] + eps)
            found = prepared.medium_at(past)
            paths.pos[cracked] = past
            paths.medium[cracked] = np.where(found == med[cracked], VACUUM, found)

        # Medium collision: σs Tr / pdf, then a new direction by HG.
        old = paths.power[collide]
        new = old * free_flight.collision_weight(sigma_t[med[collide]], sigma_s[med[collide]],
                                                 grey[med[collide]], d[collide])
        ledger.absorbed_medium += (old - new).sum(axis=0)
        paths.power[collide] = new
        if store_points:
            points.append(PointBatch.build(
                paths.pos[collide] + paths.dir[collide] * d[collide, None], paths.dir[collide],
                new, med[collide], paths.bounce[collide]))
        paths.pos[collide] = paths.pos[collide] + paths.dir[collide] * d[collide, None]
        paths.dir[collide] = hg_sample(paths.dir[collide], g[med[collide]],
                                       u[collide, 2], u[collide, 3])

        escaped = (tri == MISS) & ~collide & ~cracked
        ledger.escaped += paths.power[escaped].sum(axis=0)

        surface = ~collide & ~escaped & ~cracked
        scattered = collide.copy()
        surface_event = np.zeros(len(paths), bool)
        if surface.any():
            surface_event = _surface_interaction(prepared, paths, surface, t, tri, u, ledger, eps,
                                                 photons)
            scattered |= surface_event
        alive = ~escaped

        # Count the scattering event; paths past max_bounces stop here with their power.
        paths.bounce[scattered] += 1
        over = scattered & (paths.bounce > settings.max_bounces)
        ledger.truncated += paths.power[over].sum(axis=0)
        alive &= ~over

        # Russian roulette on throughput relative to the emitted power.
        rr = scattered & alive & (paths.bounce >= ROULETTE_AFTER)
        with np.errstate(divide="ignore", invalid="ignore"):
            q = np.clip(paths.power.max(axis=1) / paths.initial_max, 0.0, 1.0)
        q = np.nan_to_num(q, nan=0.0)
        killed = rr & (u[:, 5] >= q)
        boosted = rr & ~killed & (q < 1.0)
        before = paths.power[boosted].copy()
        paths.power[boosted] /= q[boosted, None]
        ledger.roulette += paths.power[killed].sum(axis=0)
        ledger.roulette -= (paths.power[boosted] - before).sum(axis=0)
        alive &= ~killed
        alive &= np.any(paths.power > 0, axis=1)  # absorbed completely (albedo 0)
        paths.keep(alive)
    else:
        ledger.truncated += paths.power.sum(axis=0)
        log.warning("pass %d: %d light paths still bouncing after %d steps were cut",
                    pass_index, len(paths), MAX_STEPS)

    batch = BeamBatch.concatenate(beams)
    if batch.dropped_nonfinite:
        log.warning("pass %d: %d beams with non-finite values dropped", pass_index,
                    batch.dropped_nonfinite)
    counters = {"Shooter/paths leaked through cracks": leaked_paths,
                "Delta tracking/tentative collisions": tally.get("tentative", 0),
                "Delta tracking/paths outside their grid": tally.get("outside", 0)}
    return ShotPass(batch, ledger, n_paths, PointBatch.concatenate(points),
                    SurfacePhotonBatch.concatenate(photons or []), counters)


def _surface_interaction(prepared: PreparedScene, paths: _Paths, mask: np.ndarray,
                         t: np.ndarray, tri: np.ndarray, u: np.ndarray, ledger: EnergyLedger,
                         eps: float, photons: list[SurfacePhotonBatch] | None = None) -> np.ndarray:
    """Move the paths in `mask` to their surface hit and scatter or cross there; with a
    `photons` list, append the surface photons of the diffuse hits that direct lighting
    does not see (bounce ≥ 1, module docstring), with their incident flux.

    Returns the mask (over all paths) of those that had a scattering event (not NULL).
    """
    stab = prepared.surfaces
    idx = np.flatnonzero(mask)
    hit_tri = tri[idx]
    surf = prepared.triangle_surface[hit_tri]
    kind = stab.kind[surf]
    normal = prepared.triangle_normal[hit_tri]
    wi = paths.dir[idx]
    hit = paths.pos[idx] + wi * t[idx, None]
    n_f = facing(normal, wi)  # towards the side the photon came from
    new_dir = wi.copy()
    crossed = np.zeros(len(idx), bool)

    null = kind == NULL
    crossed[null] = True

    diffuse = kind == DIFFUSE
    albedo = stab.albedo[surf[diffuse]]
    old = paths.power[idx[diffuse]]
    if photons is not None:
        indirect = paths.bounce[idx[diffuse]] >= 1
        photons.append(SurfacePhotonBatch.build(
            hit[diffuse][indirect], n_f[diffuse][indirect], wi[diffuse][indirect],
            old[indirect], surf[diffuse][indirect], paths.bounce[idx[diffuse]][indirect]))
    paths.power[idx[diffuse]] = old * albedo
    ledger.absorbed_surface += (old * (1.0 - albedo)).sum(axis=0)
    new_dir[diffuse] = sample_diffuse(n_f[diffuse], u[idx[diffuse], 2], u[idx[diffuse], 3])

    mirror = kind == MIRROR
    new_dir[mirror] = reflect(wi[mirror], n_f[mirror])

    glass = kind == DIELECTRIC
    new_dir[glass], crossed[glass] = sample_dielectric(wi[glass], normal[glass],
                                                       stab.ior[surf[glass]], u[idx[glass], 4])

    # Crossing puts the path in the medium on the far side of the surface.
    side = np.where(crossed[:, None], -n_f, n_f)
    paths.pos[idx] = hit + side * eps
    to_front = np.einsum("nc,nc->n", normal, wi) > 0
    paths.medium[idx[crossed]] = prepared.medium_across(surf[crossed], to_front[crossed],
                                                        paths.pos[idx[crossed]])
    paths.dir[idx] = new_dir
    event = np.zeros(len(mask), bool)
    event[idx] = ~null
    return event
