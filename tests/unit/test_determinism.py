"""Same scene and seed give the same beams and a bit-identical EXR; pass i does not depend on
which passes ran before it."""

from __future__ import annotations

import subprocess
import sys

import numpy as np

from beamviz.output.exr import read_exr
from beamviz.scene.prepare import prepare
from beamviz.shoot.shooter import shoot_pass
from tests.scenes import fog_box


def test_pass_streams_are_independent_of_history():
    prepared = prepare(fog_box(**{"render.max_bounces": 8}))
    direct = shoot_pass(prepared, 5).beams.data
    for i in range(1, 5):
        shoot_pass(prepared, i)
    again = shoot_pass(prepared, 5).beams.data
    assert direct.tobytes() == again.tobytes()
    assert shoot_pass(prepared, 6).beams.data.tobytes() != direct.tobytes()


def test_two_renders_give_bit_identical_exr(tmp_path):
    outs = []
    for name in ("a.exr", "b.exr"):
        out = tmp_path / name
        subprocess.run([sys.executable, "-m", "beamviz.cli", "render", "scenes/spotlight_fog.toml",
                        "-o", str(out), "--width", "24", "--height", "16", "--passes", "2",
                        "--beams-per-pass", "500", "--quiet"], check=True, capture_output=True)
        outs.append(read_exr(out))
    (a, meta_a), (b, meta_b) = outs
    assert a.tobytes() == b.tobytes() and meta_a == meta_b
    assert a.shape == (16, 24, 3) and np.all(np.isfinite(a)) and a.max() > 0
    assert meta_a["seed"] == "1" and meta_a["passes"] == "2"


def test_skipping_beams_leaves_the_points_and_the_ledger_unchanged():
    """Point-data estimators shoot without storing beams; storing draws no random numbers, so
    their photons are the ones a full shot makes."""
    prepared = prepare(fog_box(**{"render.max_bounces": 4}))
    full = shoot_pass(prepared, 3, 2000, store_points=True)
    points_only = shoot_pass(prepared, 3, 2000, store_points=True, store_beams=False)
    assert len(points_only.beams) == 0 and len(full.beams) > 0
    assert points_only.points.data.tobytes() == full.points.data.tobytes()
    assert np.array_equal(points_only.ledger.accounted(), full.ledger.accounted())
