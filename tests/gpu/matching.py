"""The GPU = CPU check shared by the splat-pass tests: the same photon data through both
backends, compared by relative RMSE (the GPU works in float32)."""

from __future__ import annotations

import numpy as np

from beamviz.accuracy.metrics import rel_rmse

TOLERANCE = 1e-3  # relative RMSE, GPU (float32) against the CPU reference (float64)


def assert_matches(got: np.ndarray, ref: np.ndarray, *, min_lit: int,
                   nonnegative: bool = True) -> float:
    """Assert that `ref` lights at least `min_lit` pixels (else the case tests nothing), that
    `got` is finite (and ≥ 0 where asked) and within TOLERANCE of it; returns the error."""
    lit = int(np.count_nonzero(ref.sum(axis=2) > 0))
    assert lit >= min_lit, f"the case lights only {lit} pixels: it tests nothing"
    assert np.all(np.isfinite(got))
    if nonnegative:
        assert np.all(got >= 0)
    err = rel_rmse(got, ref)
    assert err < TOLERANCE, f"relative RMSE {err:.2e} over {lit} lit pixels"
    return err


def both_backends(ctx, prepared, beams, radius: float,
                  jitter: tuple[float, float]) -> tuple[np.ndarray, np.ndarray]:
    """One pass image of `beams` from the GPU (a fresh backend on `ctx`) and from the CPU
    reference, for `assert_matches`."""
    from beamviz.render_cpu import CpuBackend
    from beamviz.render_gpu import GpuBackend

    cpu = CpuBackend(prepared).render_pass(beams, radius, jitter)
    backend = GpuBackend(prepared, ctx)
    try:
        return backend.render_pass(beams, radius, jitter), cpu
    finally:
        backend.close()
