"""Energy bookkeeping of the shooter: emitted = absorbed + escaped (+ truncated, roulette),
checked against closed-form escape probabilities where they exist."""

from __future__ import annotations

import numpy as np

from beamviz.scene.load import load_scene
from beamviz.scene.prepare import prepare
from beamviz.shoot.shooter import shoot_pass
from tests.analytic import fibonacci_sphere
from tests.scenes import fog_box

REPO_SCENE = "scenes/spotlight_fog.toml"


def test_ledger_balances_on_bundled_scene():
    prepared = prepare(load_scene(REPO_SCENE))
    for i in (1, 2):
        ledger = shoot_pass(prepared, i).ledger
        np.testing.assert_allclose(ledger.emitted, [60.0, 57.0, 50.0], rtol=1e-12)
        np.testing.assert_allclose(ledger.accounted(), ledger.emitted, rtol=1e-10)
        assert np.all(ledger.absorbed_surface > 0) and np.all(ledger.escaped > 0)


def test_albedo_one_medium_without_surfaces_absorbs_nothing():
    scene = fog_box(**{"medium.0.sigma_a": [0.0, 0.0, 0.0], "render.max_bounces": 100000,
                       "render.beams_per_pass": 3000})
    ledger = shoot_pass(prepare(scene), 1).ledger
    assert np.all(ledger.absorbed_medium == 0.0)
    assert np.all(ledger.truncated == 0.0) and np.all(ledger.roulette == 0.0)
    np.testing.assert_allclose(ledger.escaped, ledger.emitted, rtol=1e-12)


def test_pure_absorber_escape_matches_closed_form():
    # Light off-centre in an absorbing box: P(escape) = mean over directions of e^{-σt ℓ(ω)}.
    light = np.array([0.5, -1.0, 2.0])
    sigma = 0.3
    scene = fog_box(**{"medium.0.sigma_a": [sigma] * 3, "medium.0.sigma_s": [0.0] * 3,
                       "light.0.position": light.tolist(), "render.beams_per_pass": 200000})
    ledger = shoot_pass(prepare(scene), 1).ledger
    dirs = fibonacci_sphere(400000)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.maximum((-4.0 - light) / dirs, (4.0 - light) / dirs)
    exit_len = np.nanmin(t, axis=1)
    expected = np.mean(np.exp(-sigma * exit_len))
    got = ledger.escaped[0] / ledger.emitted[0]
    std = np.sqrt(expected * (1 - expected) / 200000)
    assert abs(got - expected) < 4 * std, (got, expected, std)
    np.testing.assert_allclose(ledger.absorbed_medium + ledger.escaped, ledger.emitted,
                               rtol=1e-12)
