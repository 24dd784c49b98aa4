"""`BeamBatch`: one pass's photon beams, the record that crosses from the CPU to the GPU.

A beam is a segment x(v) = origin + v·direction, 0 ≤ v ≤ length, carrying `power` at its
start (uncollided flux; Tr_b(v) is applied by the estimator). Power is already divided by the
number of light paths of the pass. The firewall (`beam_verdict`: `BeamBatch.from_records`,
which `build` calls, asks it of every record, and the shooter's kernel of every beam it
writes) drops beams that would poison a running average (non-finite values, zero power, zero
length) and counts them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np


def join_records(parts: list[np.ndarray], dtype: np.dtype) -> np.ndarray:
    """np.concatenate of 1-D structured arrays of `dtype`, copied as bytes: numpy copies
    records with array fields one field at a time, 4× slower than the bytes."""
    if not parts:
        return np.zeros(0, dtype)
    if all(part.dtype == dtype and part.flags.c_contiguous for part in parts):
        return np.concatenate([part.view(np.uint8) for part in parts]).view(dtype)
    return np.concatenate(parts).astype(dtype, copy=False)


class _Records:
    """A batch's structured array `data`: its length, and a field's column by name."""

    data: np.ndarray

    def __len__(self) -> int:
        return len(self.data)

    def __getitem__(self, field: str) -> np.ndarray:
        return self.data[field]


BEAM_DTYPE = np.dtype([
    # Filled by the shooter:
    ("origin", np.float64, 3),     # start point, world space, m
    ("direction", np.float64, 3),  # unit travel direction
    ("length", np.float64),        # segment length, m (> 0)
    ("power", np.float64, 3),      # flux at the start, W (≥ 0)
    ("medium", np.int32),          # medium id the beam lies in
    ("bounce", np.int32),          # scattering events before this segment (0 = from a light)
    ("path", np.int32),            # light path index within the pass (for diagnostics)
    ("width", np.float64, 2),      # kernel radius at pass 1 at the start and at the end, m
                                   # (linear between; photon differentials, docs/theory.md §7)
])


@dataclass(frozen=True)
class BeamBatch(_Records):
    """A structured array of `BEAM_DTYPE` plus the firewall's count of dropped beams."""

    data: np.ndarray
    dropped_nonfinite: int = 0
    dropped_empty: int = 0

    @staticmethod
    def empty() -> BeamBatch:
        return BeamBatch(np.zeros(0, BEAM_DTYPE))

    @staticmethod
    def build(origin, direction, length, power, medium, bounce, path, width=0.0) -> BeamBatch:
        """Assemble a batch from its columns and apply the firewall (`from_records`). `width`
        (B, 2) is only read with adaptive beam widths (render.beam_width)."""
        data = np.empty(len(length), BEAM_DTYPE)
        data["origin"], data["direction"], data["length"] = origin, direction, length
        data["power"], data["medium"], data["bounce"], data["path"] = power, medium, bounce, path
        data["width"] = width
        return BeamBatch.from_records(data)

    @staticmethod
    def from_records(data: np.ndarray) -> BeamBatch:
        """The firewall over filled `BEAM_DTYPE` records (invariants: finite, length > 0,
        power ≥ 0 and not all zero; `beam_verdict`): the records themselves when all pass,
        else a copy of those that do."""
        keep = np.empty(len(data), bool)
        nonfinite, empty = _screen(data["origin"], data["direction"], data["length"],
                                   data["power"], keep)
        if nonfinite or empty:
            data = data[keep]
        return BeamBatch(data, nonfinite, empty)

    @staticmethod
    def concatenate(batches: list[BeamBatch]) -> BeamBatch:
        if not batches:
            return BeamBatch.empty()
        return BeamBatch(join_records([b.data for b in batches], BEAM_DTYPE),
                         sum(b.dropped_nonfinite for b in batches),
                         sum(b.dropped_empty for b in batches))


# What the firewall makes of one beam: kept, non-finite, or empty (zero length, a negative
# power, or no power at all).
BEAM_KEPT, BEAM_NONFINITE, BEAM_EMPTY = 0, 1, 2


@numba.njit(cache=True, nogil=True)
def beam_verdict(o0, o1, o2, d0, d1, d2, length, p0, p1, p2):
    """The firewall's verdict on one beam (BEAM_KEPT, BEAM_NONFINITE or BEAM_EMPTY), from
    its values as scalars: the shooter's kernel asks it of each beam as it writes it, before
    the record leaves the registers. A non-finite beam counts as non-finite whatever else it
    breaks. Comparisons only, so NaN needs no guard: it fails every one of them."""
    if not (math.isfinite(o0) and math.isfinite(o1) and math.isfinite(o2)
            and math.isfinite(d0) and math.isfinite(d1) and math.isfinite(d2)
            and math.isfinite(length) and math.isfinite(p0) and math.isfinite(p1)
            and math.isfinite(p2)):
        return BEAM_NONFINITE
    if (length > 0 and p0 >= 0 and p1 >= 0 and p2 >= 0
            and (p0 > 0 or p1 > 0 or p2 > 0)):
        return BEAM_KEPT
    return BEAM_EMPTY


@numba.njit(cache=True, nogil=True)
def _screen(origin, direction, length, power, keep):
    """One sweep of `BeamBatch.from_records`'s checks over the records' columns: `keep` per
    beam, and (non-finite, empty) counts."""
    nonfinite = 0
    empty = 0
    for i in range(len(length)):
        verdict = beam_verdict(origin[i, 0], origin[i, 1], origin[i, 2], direction[i, 0],
                               direction[i, 1], direction[i, 2], length[i], power[i, 0],
                               power[i, 1], power[i, 2])
        keep[i] = verdict == BEAM_KEPT
        nonfinite += verdict == BEAM_NONFINITE
        empty += verdict == BEAM_EMPTY
    return nonfinite, empty


POINT_DTYPE = np.dtype([
    # Filled by the shooter at each medium collision (the course's storeVolumePhoton):
    ("position", np.float64, 3),   # collision point, world space, m
    ("direction", np.float64, 3),  # unit travel direction arriving at the collision
    ("power", np.float64, 3),      # flux with σs/σt folded in (spectral MIS weight), W
    ("medium", np.int32),          # medium id
    ("bounce", np.int32),          # scattering events before the segment that ended here
])


@dataclass(frozen=True)
class PointBatch(_Records):
    """One pass's volume photons. Their power carries the collision weight σs Tr / pdf
    (σs/σt in grey media), so point-data estimators take no explicit σs (docs/theory.md §1)."""

    data: np.ndarray

    @staticmethod
    def build(position, direction, power, medium, bounce) -> PointBatch:
        data = np.zeros(len(position), POINT_DTYPE)
        data["position"], data["direction"], data["power"] = position, direction, power
        data["medium"], data["bounce"] = medium, bounce
        keep = np.all(np.isfinite(data["power"]), axis=1) & np.any(data["power"] > 0, axis=1)
        return PointBatch(data[keep])

    @staticmethod
    def concatenate(batches: list[PointBatch]) -> PointBatch:
        if not batches:
            return PointBatch(np.zeros(0, POINT_DTYPE))
        return PointBatch(join_records([b.data for b in batches], POINT_DTYPE))


SURFACE_PHOTON_DTYPE = np.dtype([
    # Filled by the shooter at each diffuse hit that direct lighting cannot see (the course's
    # storeSurfacePhoton; which hits those are: beamviz/shoot/shooter.py, docs/numerics.md):
    ("position", np.float64, 3),   # hit point on the surface, world space, m
    ("normal", np.float64, 3),     # unit geometric normal turned toward the arriving photon
    ("direction", np.float64, 3),  # unit travel direction arriving at the surface
    ("power", np.float64, 3),      # incident flux (before the albedo) × |wi·n_s|/|wi·n_g|, W
    ("surface", np.int32),         # surface id (row of the prepared surface table)
    ("bounce", np.int32),          # scattering events before the hit (≥ 1)
])


@dataclass(frozen=True)
class SurfacePhotonBatch(_Records):
    """One pass's surface photons: the flux arriving at diffuse surfaces by indirect paths.
    The radiance estimate is L = (albedo/π) Σ K_r(d) Φ (beamviz/estimators/surface_photons)."""

    data: np.ndarray

    @staticmethod
    def empty() -> SurfacePhotonBatch:
        return SurfacePhotonBatch(np.zeros(0, SURFACE_PHOTON_DTYPE))

    @staticmethod
    def build(position, normal, direction, power, surface, bounce) -> SurfacePhotonBatch:
        """Assemble a batch, keeping photons that are finite and carry power (firewall)."""
        data = np.zeros(len(position), SURFACE_PHOTON_DTYPE)
        data["position"], data["normal"], data["direction"] = position, normal, direction
        data["power"], data["surface"], data["bounce"] = power, surface, bounce
        finite = (np.all(np.isfinite(data["position"]), axis=1)
                  & np.all(np.isfinite(data["power"]), axis=1))
        data["power"][~finite] = 0.0  # no comparison ever sees a NaN
        keep = finite & np.all(data["power"] >= 0, axis=1) & np.any(data["power"] > 0, axis=1)
        return SurfacePhotonBatch(data[keep])

    @staticmethod
    def concatenate(batches: list[SurfacePhotonBatch]) -> SurfacePhotonBatch:
        if not batches:
            return SurfacePhotonBatch.empty()
        return SurfacePhotonBatch(join_records([b.data for b in batches],
                                               SURFACE_PHOTON_DTYPE))
