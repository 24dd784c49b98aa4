"""beamviz against Mitsuba 3's volumetric path tracer on small media scenes: the test that
beamviz's radiometry (light intensities, σs placement, HG orientation, transmittance on both
legs, shapes standing in media, media bounded by shapes, multiple scattering) is right.

Every comparison carries both renderers' noise (tests/reference/agreement.py): Mitsuba's from
its two halves, beamviz's from the spread of its passes. The tolerances, and what was
measured when they were set (GPU backend on llvmpipe; the CPU backend gives the same images
to float32 rounding):

- image mean: |beamviz/Mitsuba − 1| < 1.5 % and |z| < 4 per channel. Measured for the spot
  into fog at 64 passes: −0.6 … −1.0 % (z ≈ −2.7) with the scene's seed 3; the same
  difference at radii 0.015 … 0.06 (so it is not the kernel's bias) and +0.04 … −0.35 % with
  seeds 4 … 7, so beamviz's pass noise; −0.2 … −0.3 % at 256 passes. Fog sphere +0.2 %,
  multiple scattering +0.02 %, grid smoke +0.4 %.
- block means (4×4 pixels): |z| below the two-sided 1 % level with a Šidák correction for
  the scenes without hard light edges in view (measured max 2.0 and 2.1 against ~3.9); the
  spot into fog has its cone's edges and the beam's entry face in view, where one jitter
  offset per pass moves every edge together (a left/right pattern of ±5 % in the edge blocks
  at 64 passes), so there only the noise-corrected relative RMSE of the block means is
  bounded: < 3.5 % (measured 2.5 %), and it must fall with passes (3.1 % at 16). The others:
  < 2.5 % (measured 1.3 % and 0.7 %).
"""

from __future__ import annotations

import numpy as np
import pytest

from beamviz.accuracy.mitsuba_scene import convert
from beamviz.accuracy.reference import render_spec
from beamviz.scene.prepare import prepare
from tests.reference import scenes
from tests.reference.agreement import compare, render_beamviz

SPP = 8192
PASSES = 64


def _agreement(mi, make_backend, scene, passes=PASSES, snapshots=()):
    prepared = prepare(scene)
    ref = render_spec(convert(prepared), spp=SPP, seed=2)
    run, kept = render_beamviz(prepared, make_backend(prepared), passes, snapshots=snapshots)
    a = compare(run, ref)
    print(a.describe())
    return a, run, ref, kept


def _assert_means_agree(a) -> None:
    """The image means agree per channel: within 1.5 % and |z| < 4 (the docstring's bound)."""
    assert np.all(np.abs(a.mean_rel_diff) < 0.015), a.describe()
    assert np.all(np.abs(a.mean_z) < 4.0), a.describe()


@pytest.mark.parametrize("block_material", ["diffuse", "mirror"])
def test_spot_shining_into_fog(mi, make_backend, block_material):
    """Spot outside a fog box (g = 0.5, chromatic σs), a diffuse floor in the fog and a block
    that is diffuse or a mirror (with max_bounces = 0 and camera_depth = 0 a mirror only
    casts a shadow and looks black in both renderers; the mirror seen by the camera is
    tests/reference/test_camera_paths_mitsuba.py's case)."""
    material = ({"type": "mirror"} if block_material == "mirror"
                else {"type": "diffuse", "albedo": [0.2, 0.5, 0.8]})
    scene = scenes.build(scenes.SPOT_INTO_FOG, **{"shape.1.material": material,
                                                  "render.camera_depth": 0})
    a, _, ref, kept = _agreement(mi, make_backend, scene, snapshots=(16,))
    _assert_means_agree(a)
    assert a.block_rel_rmse < 0.035, a.describe()
    # The error keeps falling with passes (measured 3.1 % → 2.3 % from 16 to 64 passes).
    from beamviz.accuracy import metrics

    early = metrics.block_rel_rmse(kept[16], ref.image, 4, ref.variance)
    assert a.block_rel_rmse < 0.9 * early, (early, a.block_rel_rmse)


def test_point_light_and_fog_bounded_by_a_sphere(mi, make_backend):
    """A null sphere holds the smoke (σt > 1: Mitsuba's `scale`), backward scattering."""
    a, *_ = _agreement(mi, make_backend, scenes.build(scenes.POINT_FOG_SPHERE))
    _assert_means_agree(a)
    assert a.block_z_max < a.block_z_limit, a.describe()
    assert a.block_rel_rmse < 0.025, a.describe()


def test_multiple_scattering(mi, make_backend):
    """max_bounces = 4 against Mitsuba's max_depth = 6 (a medium-only scene, so beamviz's
    direct-only surfaces do not matter)."""
    a, *_ = _agreement(mi, make_backend, scenes.build(scenes.SPOT_MULTIPLE))
    _assert_means_agree(a)
    assert a.block_z_max < a.block_z_limit, a.describe()
    assert a.block_rel_rmse < 0.025, a.describe()


def test_indirect_light_on_surfaces(mi, make_backend):
    """The spot into fog with max_bounces = 3: the floor and the block get light scattered by
    the fog and bounced off each other, which beamviz carries in surface photons (2D kernel,
    r² rule) and Mitsuba by path tracing; every pixel is compared, surfaces included.
    Measured (GPU, 64 passes): mean −0.1 … −0.3 % (|z| < 0.8) with seed 4; seeds 5 and 6
    give −0.2 % and −0.55 %, and seed 3 (the fog box's) −0.8 … −1.3 % as without indirect
    light (its pass noise, see above); block rel RMSE 1.1 … 1.5 % (2.0 % with seed 3)."""
    scene = scenes.build(scenes.SPOT_INTO_FOG, **{"render.max_bounces": 3, "render.seed": 4})
    a, *_ = _agreement(mi, make_backend, scene)
    _assert_means_agree(a)
    assert a.block_rel_rmse < 0.025, a.describe()


def test_spot_into_grid_smoke(mi, make_backend):
    """A grid medium (Mitsuba `heterogeneous` with the same density grid): delta tracking,
    the density at the blur point, transmittance through the grid on both legs (deep shadow
    maps on the GPU, ray marching on the CPU) and the floor's direct light through it.
    Measured (GPU): mean +0.39 % (z 1.6), block |z| max 2.2 against 4.0, block rel RMSE
    1.3 %; the cone's edges are in view, so as for the fog box only the RMSE is bounded."""
    a, *_ = _agreement(mi, make_backend, scenes.build(scenes.SPOT_INTO_SMOKE))
    _assert_means_agree(a)
    assert a.block_rel_rmse < 0.025, a.describe()
