"""The shooter's pass-level beam records: each step's ranges closed up in order, and growth."""

from __future__ import annotations

import numpy as np

from beamviz.beams import BEAM_DTYPE
from beamviz.scene.prepare import prepare
from beamviz.shoot import shooter
from beamviz.shoot.shooter import _BeamRecords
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
        ranges = [(c, c * width, min(n, (c + 1) * width)) for c in range(len(counts))]
        columns = records.step(n)
        for (_, lo, _), k in zip(ranges, counts, strict=True):
            _fill(columns, range(lo, lo + k), tag)
            expected += [tag + lo + j for j in range(k)]
        records.close_gaps(ranges, [(k, 0, 0) for k in counts])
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
