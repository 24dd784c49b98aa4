"""The beam firewall (`BeamBatch.build`): which beams it drops, how it counts them, and that
the beams it keeps come through unchanged and in order."""

from __future__ import annotations

import numpy as np

from beamviz.beams import BEAM_DTYPE, BeamBatch, join_records


def _columns(n: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    direction = rng.normal(size=(n, 3))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    return [rng.normal(size=(n, 3)), direction, rng.uniform(0.1, 2.0, n),
            rng.uniform(0.0, 1.0, (n, 3)), rng.integers(0, 4, n), rng.integers(0, 9, n),
            np.arange(n), rng.uniform(0.01, 0.05, (n, 2))]


def _reference(origin, direction, length, power, medium, bounce, path, width):
    """The firewall's rules, written out row by row."""
    kept, nonfinite, empty = [], 0, 0
    for i in range(len(length)):
        values = np.concatenate([origin[i], direction[i], [length[i]], power[i]])
        if not np.all(np.isfinite(values)):
            nonfinite += 1
        elif length[i] > 0 and np.all(power[i] >= 0) and np.any(power[i] > 0):
            kept.append(i)
        else:
            empty += 1
    return np.array(kept, int), nonfinite, empty


def test_clean_columns_come_through_unchanged():
    cols = _columns(1000)
    batch = BeamBatch.build(*cols)
    assert batch.data.dtype == BEAM_DTYPE and len(batch) == 1000
    assert batch.dropped_nonfinite == 0 and batch.dropped_empty == 0
    for name, col in zip(BEAM_DTYPE.names, cols, strict=True):
        assert np.array_equal(batch[name], col), name


def test_firewall_drops_and_counts_each_kind_of_bad_beam():
    cols = _columns(200, seed=1)
    origin, direction, length, power = cols[:4]
    with np.errstate(invalid="ignore"):
        origin[3, 1] = np.nan
        direction[7, 2] = np.inf
        length[11] = np.nan
        length[12] = -np.inf
        power[13, 0] = np.inf
        power[14] = [np.nan, -1.0, 0.0]      # non-finite wins over negative
        length[20] = 0.0                      # empty: zero length
        length[21] = -0.5                     # empty: negative length
        power[22] = [0.0, 0.0, 0.0]           # empty: no power
        power[23] = [1.0, -1e-30, 2.0]        # empty: a negative channel
        power[24] = [-0.0, 0.0, 0.0]          # empty: signed zeros only
        power[25] = [0.0, 0.0, 1e-300]        # kept: one channel with power
    keep, nonfinite, empty = _reference(*cols)
    assert (nonfinite, empty) == (6, 5)
    batch = BeamBatch.build(*cols)
    assert (batch.dropped_nonfinite, batch.dropped_empty) == (nonfinite, empty)
    assert np.array_equal(batch["path"], keep)  # kept in order
    for name, col in zip(BEAM_DTYPE.names, cols, strict=True):
        assert np.array_equal(batch[name], col[keep]), name


def test_everything_dropped_and_nothing_given():
    cols = _columns(5)
    cols[2][:] = 0.0
    batch = BeamBatch.build(*cols)
    assert len(batch) == 0 and batch.dropped_empty == 5 and batch.dropped_nonfinite == 0
    empty = BeamBatch.build(*(c[:0] for c in _columns(3)))
    assert len(empty) == 0 and empty.dropped_empty == 0 == empty.dropped_nonfinite


def test_concatenate_sums_the_counters():
    a, b = _columns(10, seed=2), _columns(10, seed=3)
    a[2][0] = np.nan
    b[2][1:3] = 0.0
    joined = BeamBatch.concatenate([BeamBatch.build(*a), BeamBatch.build(*b)])
    assert len(joined) == 17
    assert (joined.dropped_nonfinite, joined.dropped_empty) == (1, 2)


def test_records_that_all_pass_are_not_copied():
    clean = BeamBatch.build(*_columns(50)).data
    assert BeamBatch.from_records(clean).data is clean
    dirty = clean.copy()
    dirty["length"][4] = 0.0
    screened = BeamBatch.from_records(dirty)
    assert not np.shares_memory(screened.data, dirty) and len(screened) == 49
    assert screened.dropped_empty == 1 and dirty["length"][4] == 0.0  # input left as it was


def test_join_records_is_concatenate():
    a, b = BeamBatch.build(*_columns(7)).data, BeamBatch.build(*_columns(5, seed=4)).data
    for parts in ([a, b], [a[1:4], b[::2]], [a]):
        joined = join_records(parts, BEAM_DTYPE)
        assert joined.dtype == BEAM_DTYPE
        assert joined.tobytes() == np.concatenate(parts).tobytes()
    assert len(join_records([], BEAM_DTYPE)) == 0
