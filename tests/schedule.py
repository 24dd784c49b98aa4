"""The progressive radius schedule written out independently of beamviz.progressive, and a
backend wrapper that records the radii the renderer hands to each pass, for checking the
schedule as wired through `Renderer` on every backend."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from beamviz.render import Renderer

PASSES = (1, 2, 3, 7, 40, 1000)  # pass indices whose radii are checked
ALPHAS = (0.3, 0.8, 1.0)


def closed_form_radius(i: int, r1: float, alpha: float, dimension: int) -> float:
    """r_i = r_1 (Γ(i+α)/(Γ(1+α)Γ(i+1)))^(1/D), docs/theory.md §3.1 (no floor: the cases checked
    stay far above it)."""
    log_ratio = math.lgamma(i + alpha) - math.lgamma(1.0 + alpha) - math.lgamma(i + 1.0)
    return r1 * math.exp(log_ratio / dimension)


class RecordingBackend:
    """Forwards to `inner` and records (pass_index, radius, surface_radius) of each pass."""

    def __init__(self, inner: Any) -> None:
        self.inner = inner
        self.name = inner.name
        self.blur_dimension = inner.blur_dimension
        self.needs_points = inner.needs_points
        self.calls: list[tuple[int, float, float]] = []

    def render_pass(self, beams, radius, jitter, points=None, pass_index=1, camera=None, *,
                    surface_photons=None, surface_radius=0.0) -> np.ndarray:
        self.calls.append((pass_index, radius, surface_radius))
        return self.inner.render_pass(beams, radius, jitter, points, pass_index, camera,
                                      surface_photons=surface_photons,
                                      surface_radius=surface_radius)

    @property
    def stage_seconds(self):
        return self.inner.stage_seconds

    @property
    def shadow_maps_built(self) -> int:
        return self.inner.shadow_maps_built

    def pack_ahead(self, batches, camera) -> None:
        self.inner.pack_ahead(batches, camera)

    def close(self) -> None:
        self.inner.close()


def check_schedule(renderer: Renderer, dimension: int) -> None:
    """`Renderer.radius(i)` follows the closed form with the estimator's blur dimension and
    `Renderer.surface_radius(i)` with D = 2, for every pass in PASSES."""
    s = renderer.prepared.settings
    r1, rs1 = s.radius, renderer.prepared.surface_radius
    for i in PASSES:
        assert renderer.radius(i) == pytest.approx(
            closed_form_radius(i, r1, s.alpha, dimension), rel=1e-12), i
        assert renderer.surface_radius(i) == pytest.approx(
            closed_form_radius(i, rs1, s.surface_alpha, 2), rel=1e-12), i


def check_radii_handed_to_backend(renderer: Renderer, dimension: int,
                                  passes: tuple[int, ...] = (1, 2, 9)) -> None:
    """`run_pass(i)` hands the backend the closed-form radii of pass i (renderer.backend
    must be a RecordingBackend)."""
    backend = renderer.backend
    assert isinstance(backend, RecordingBackend)
    s = renderer.prepared.settings
    for i in passes:
        renderer.run_pass(i)
        index, radius, surface_radius = backend.calls[-1]
        assert index == i
        assert radius == pytest.approx(closed_form_radius(i, s.radius, s.alpha, dimension),
                                       rel=1e-12), i
        assert surface_radius == pytest.approx(
            closed_form_radius(i, renderer.prepared.surface_radius, s.surface_alpha, 2),
            rel=1e-12), i
    assert len(backend.calls) == len(passes)
