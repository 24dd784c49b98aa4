"""Accuracy: error metrics, reference images from an independent renderer, error-vs-time runs.

- `metrics`: relative MSE/RMSE over an image or a region, block means, trimmed errors, and the
  noise of a reference measured from two independent halves (numpy only).
- `mitsuba_scene`: a beamviz scene as a Mitsuba 3 scene (`volpath`), or a one-line refusal
  naming the feature that has no exact equivalent.
- `reference`: renders, caches (by scene hash), saves and loads reference images.
- `converge`: runs the progressive renderer against a reference and records the error after
  every pass (CSV, plots, time-to-error table).
- `plots`: matplotlib (Agg) figures of those runs.

Only `mitsuba_scene` and `reference` import Mitsuba, and only when called; nothing here
imports moderngl unless the GPU backend is asked for.
"""

from beamviz.accuracy.converge import run_converge
from beamviz.accuracy.metrics import live_error
from beamviz.accuracy.reference import load_reference, make_reference

__all__ = ["live_error", "load_reference", "make_reference", "run_converge"]
