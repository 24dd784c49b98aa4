"""`Renderer.run` shoots pass i + 1 on a worker thread while pass i is evaluated; the image
must be bit-identical to running the passes one after another."""

from __future__ import annotations

import numpy as np

from beamviz.render import Renderer
from beamviz.render_cpu import CpuBackend
from beamviz.scene.prepare import prepare
from tests.scenes import fog_box


def test_overlapped_run_equals_sequential_passes():
    prepared = prepare(fog_box(**{"render.beams_per_pass": 500, "render.max_bounces": 2}))
    sequential = Renderer(prepared, CpuBackend(prepared))
    images = [sequential.run_pass(i) for i in range(1, 6)]
    overlapped = Renderer(prepared, CpuBackend(prepared))
    assert overlapped.run(5) == 5
    np.testing.assert_array_equal(overlapped.image, np.mean(images, axis=0))
    np.testing.assert_array_equal(overlapped.image, sequential.image)


def test_stopping_early_drops_the_shot_made_ahead():
    prepared = prepare(fog_box(**{"render.beams_per_pass": 300}))
    renderer = Renderer(prepared, CpuBackend(prepared))
    assert renderer.run(10, on_pass=lambda i: i < 3) == 3
    assert renderer.counters.values["Shooter/light paths"] == 3 * 300
    assert renderer.run(4) == 4  # continues with pass 4
