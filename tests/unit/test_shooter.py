"""The shooter's pass-level beam records (each step's ranges closed up in order, and growth),
its ranges and its split random draws."""

from __future__ import annotations

import itertools

import numpy as np

from beamviz.beams import BEAM_DTYPE
from beamviz.scene.prepare import prepare
from beamviz.shoot import kernels, shooter
from beamviz.shoot.rng import SplitDraws, pass_rng
from beamviz.shoot.shooter import MIN_RANGE, _BeamRecords, _ranges
from tests.scenes import fog_box


def _fill(columns, rows: np.ndarray, tag: int) -> None:
    """Write beams `tag + row` at the given rows of a step's columns."""
    origin, direction, length, power, medium, bounce, path, width = columns
    for row in rows:
        origin[row] = direction[row] = power[row] = (tag + row, 0.0, 1.0)
        length[row] = 1.0
        width[row] = (tag + row, 0.5)
        medium[row] = bounce[row] = 0
        path[row] = tag + row


def test_ranges_close_up_in_order_and_the_buffer_grows():
    records = _BeamRecords(10)  # too small for the second step: it must grow
    expected = []
    for tag, n, counts in ((1000, 9, (3, 0, 2)), (2000, 25, (5, 4, 1, 3)), (3000, 2, (1,))):
        width = -(-n // len(counts))
        ranges = [(c * width, min(n, (c + 1) * width)) for c in range(len(counts))]
        base = records.reserve(n)
        for (lo, _), k in zip(ranges, counts, strict=True):
            _fill(records.columns, range(base + lo, base + lo + k), tag - base)
            expected += [tag + lo + j for j in range(k)]
        records.close_gaps(ranges, [(k, 0, 0, 0) for k in counts])
    data = records.data()
    assert data.dtype == BEAM_DTYPE and len(data) == len(expected)
    assert list(data["path"]) == expected
    assert np.array_equal(data["origin"][:, 0], np.array(expected, float))


def test_a_pass_that_outgrows_the_first_guess_gives_the_same_beams(monkeypatch):
    """Albedo-one fog and many bounces leave far more beams than the first guess."""
    prepared = prepare(fog_box(**{"medium.0.sigma_a": [0.0, 0.0, 0.0],
                                  "render.max_bounces": 1000}))
    roomy = shooter.shoot_pass(prepared, 2, 500).beams
    assert len(roomy) > 4 * 500
    small = _BeamRecords.__init__

    def tiny(self, rows):
        small(self, min(rows, 7))

    monkeypatch.setattr(_BeamRecords, "__init__", tiny)
    grown = shooter.shoot_pass(prepared, 2, 500).beams
    assert grown.data.tobytes() == roomy.data.tobytes()


def test_ranges_cover_the_step_in_whole_ledger_blocks():
    for n in (1, 255, 256, MIN_RANGE - 1, 2 * MIN_RANGE, 10_000, 100_003):
        for threads in (1, 2, 3, 16):
            ranges = _ranges(n, threads)
            assert ranges[0][0] == 0 and ranges[-1][1] == n
            assert all(a[1] == b[0] for a, b in itertools.pairwise(ranges))
            assert all(lo % kernels.LEDGER_BLOCK == 0 and hi > lo for lo, hi in ranges)
            assert len(ranges) <= threads
            assert len(ranges) == 1 or min(hi - lo for lo, hi in ranges) >= MIN_RANGE // 2


def test_split_draws_are_one_draw():
    """Each range draws its own rows of one draw or of consecutive ones (the emission's
    light choice, then its starts); together they are the draws of one thread, and the
    generator goes on from where those leave it."""
    def generator():
        rng = pass_rng(4, 2)
        rng.random(11)
        return rng

    for widths in ((6,), (1, 3)):
        one = generator()
        expected = [one.random((5000, w)) for w in widths]
        after = one.random(3)
        for ranges in ([(0, 5000)], [(0, 2048), (2048, 5000)],
                       [(0, 1024), (1024, 2048), (2048, 5000)]):
            split = generator()
            streams = SplitDraws(split)
            got = [np.empty((5000, w)) for w in widths]
            jobs = list(zip(ranges, streams.split(ranges, *widths), strict=True))
            for (lo, hi), gens in reversed(jobs):  # in any order
                for draw, gen in zip(got, gens, strict=True):
                    gen.random(out=draw[lo:hi])
            streams.done(ranges, *widths)
            assert all(np.array_equal(g, e) for g, e in zip(got, expected, strict=True))
            assert np.array_equal(split.random(3), after)


def test_the_kernels_drop_bad_beams_as_the_firewall_does(monkeypatch):
    """Paths that start with a non-finite, an all-zero or a negative power leave beams the
    firewall drops (`beam_verdict`); the kernels drop them as they write them, count them,
    and leave every other beam as it was. With no bounces every path leaves one beam."""
    prepared = prepare(fog_box())
    clean = shooter.shoot_pass(prepared, 1, 3000).beams
    assert len(clean) == 3000 and (clean.dropped_nonfinite, clean.dropped_empty) == (0, 0)
    emit = shooter.sample_emission

    def poisoned(*args, **kwargs):
        emission = emit(*args, **kwargs)
        emission.power[3, 1] = np.nan
        emission.power[5] = 0.0
        emission.power[2900, 2] = -1.0  # in the second range
        return emission

    monkeypatch.setattr(shooter, "sample_emission", poisoned)
    for threads in (1, 2):
        shot = shooter.shoot_pass(prepared, 1, 3000, threads=threads).beams
        assert (shot.dropped_nonfinite, shot.dropped_empty) == (1, 2)
        kept = clean.data[~np.isin(clean["path"], [3, 5, 2900])]
        assert shot.data.tobytes() == kept.tobytes()
