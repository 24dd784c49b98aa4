"""The EXR header says how the image was made: every render setting, the camera and film,
the version, the scene file's SHA-256, and the standard chromaticities."""

from __future__ import annotations

import hashlib
import json
from dataclasses import fields
from pathlib import Path

import numpy as np
import OpenEXR

from beamviz import __version__, cli
from beamviz.output.exr import REC709_CHROMATICITIES, read_exr
from beamviz.scene.load import load_scene
from beamviz.scene.model import RenderSettings

SCENE = Path(__file__).resolve().parents[2] / "scenes" / "spotlight_fog.toml"


def test_the_header_holds_every_setting_and_where_the_image_came_from(tmp_path):
    out = tmp_path / "img.exr"
    assert cli.main(["render", str(SCENE), "-o", str(out), "--width", "8", "--height", "6",
                     "--beams-per-pass", "100", "--passes", "2", "--backend", "cpu",
                     "--kernel", "epanechnikov", "--max-bounces", "3", "--no-jitter",
                     "--quiet"]) == 0
    _, meta = read_exr(out)
    for field in fields(RenderSettings):
        if field.name != "passes":
            assert field.name in meta, field.name
    assert (meta["kernel"], meta["max_bounces"], meta["jitter"]) == ("epanechnikov", "3", "no")
    assert meta["version"] == __version__ and meta["passes"] == "2"
    assert meta["scene_sha256"] == hashlib.sha256(SCENE.read_bytes()).hexdigest()
    assert (meta["estimator"], meta["backend"], meta["film"]) == ("bb1d", "cpu", "8x6")
    camera = load_scene(SCENE).camera
    assert json.loads(meta["camera"])["position"] == list(camera.position)
    with OpenEXR.File(str(out)) as f:
        chromaticities = f.header()["chromaticities"]
    np.testing.assert_allclose(chromaticities, REC709_CHROMATICITIES, rtol=1e-6)
