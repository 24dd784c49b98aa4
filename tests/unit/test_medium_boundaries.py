"""Media in boxes that touch: every ray, light path and point gets the medium that really
holds it. A box's face can separate different media at different places (a box of
smoke standing on a box of haze), so crossing one looks the medium up at the point past it.

The walk's optical depth is compared with the closed form of the same chords: a ray that
kept the wrong medium past a shared face (the smoke's "outside" where the haze really is)
is off by the haze's σt times its length there.
"""

from __future__ import annotations

import numpy as np
import pytest

from beamviz.scene.load import scene_from_dict
from beamviz.scene.prepare import VACUUM, prepare
from beamviz.shoot.shooter import shoot_pass
from beamviz.tracing import walk

SMOKE, HAZE = 0, 1
SCENE = {
    "film": {"width": 8, "height": 8},
    "camera": {"position": [0.0, 1.0, 4.0], "look_at": [0.0, 0.5, 0.0], "fov": 40},
    "render": {"beams_per_pass": 4000, "max_bounces": 4, "seed": 3},
    "light": [{"type": "spot", "position": [0.0, 2.5, 0.0], "direction": [0.0, -1.0, 0.0],
               "cone_angle": 20, "power": [10.0, 10.0, 10.0]}],
    # Smoke standing on the haze: the smoke's bottom face lies in the haze's top face.
    "medium": [{"name": "smoke", "type": "homogeneous", "sigma_a": [0.2, 0.2, 0.2],
                "sigma_s": [1.0, 1.0, 1.0], "box": {"min": [-0.5, 0.3, -0.5],
                                                     "max": [0.5, 1.5, 0.5]}},
               {"name": "haze", "type": "homogeneous", "sigma_a": [0.05, 0.05, 0.05],
                "sigma_s": [0.3, 0.3, 0.3], "box": {"min": [-2.0, 0.0, -2.0],
                                                     "max": [2.0, 0.3, 2.0]}}],
}


@pytest.fixture(scope="module")
def prepared():
    return prepare(scene_from_dict(SCENE))


def _vertical(prepared, x: float, down: bool):
    """A ray along y through x (z = 0), from y = 2 down or from y = -0.5 up."""
    origin = np.array([[x, 2.0, 0.0]] if down else [[x, -0.5, 0.0]])
    direction = np.array([[0.0, -1.0 if down else 1.0, 0.0]])
    return walk(prepared, origin, direction, np.array([VACUUM]), tmax=2.5)


def _media_along(w) -> list[int]:
    lengths = np.diff(w.boundary_t[0])
    return [int(m) for m, length in zip(w.medium[0], lengths, strict=False) if length > 1e-9]


@pytest.mark.parametrize("down", [True, False])
def test_rays_through_touching_boxes(prepared, down):
    through_both = _media_along(_vertical(prepared, 0.0, down))
    beside = _media_along(_vertical(prepared, 1.0, down))
    expected = [VACUUM, SMOKE, HAZE, VACUUM]
    assert through_both == (expected if down else expected[::-1])
    assert beside == [VACUUM, HAZE, VACUUM]


def test_optical_depth_matches_the_chords(prepared):
    w = _vertical(prepared, 0.0, down=True)
    # y = 2 → 1.5 air, 1.5 → 0.3 smoke (σt 1.2), 0.3 → 0 haze (σt 0.35).
    exact = 1.2 * 1.2 + 0.3 * 0.35
    tau = w.optical_depth(prepared.media.sigma_t_uniform, w.end_t)
    np.testing.assert_allclose(tau[0], exact, rtol=1e-6)


def test_points_get_the_box_that_holds_them(prepared):
    """The probe ray from a haze point under the smoke first meets the smoke's bottom face
    from outside, whose side medium alone would say air."""
    points = np.array([[0.0, 0.5, 0.0], [0.0, 0.15, 0.0], [1.5, 0.15, 0.0], [1.5, 0.5, 0.0],
                       [0.0, 0.3 - 1e-6, 0.0], [0.0, 0.3 + 1e-6, 0.0], [0.0, 3.0, 0.0]])
    assert prepared.medium_at(points).tolist() == [SMOKE, HAZE, HAZE, VACUUM, HAZE, SMOKE,
                                                   VACUUM]


def test_light_paths_carry_the_medium_they_are_in(prepared):
    """Every stored beam starts inside the medium it is labelled with (the smoke's light
    falls through the shared face into the haze and scatters back up into the smoke)."""
    beams = shoot_pass(prepared, 1).beams
    assert len(beams) > 1000
    mid = beams["origin"] + 0.5 * beams["direction"] * beams["length"][:, None]
    labelled = beams["medium"]
    assert np.array_equal(prepared.box_medium_at(mid), labelled)
    assert {SMOKE, HAZE} <= set(np.unique(labelled).tolist())
