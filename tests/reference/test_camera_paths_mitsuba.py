"""A glass box of fog seen from outside, against Mitsuba 3's volumetric path tracer: the
camera side of a dielectric (Fresnel choice, refraction, the (n_i/n_t)² radiance factor)
and the medium estimate along the refracted segment.

The point light sits inside the box, so no light crosses the glass (no caustics for either
renderer). beamviz: single scattering (max_bounces = 0) and one specular camera event
(camera_depth = 1), so a refracted ray sees the fog up to the far wall and stops there.
Mitsuba: max_depth 3 holds exactly those paths (the glass, one medium collision, the
light): every camera path's first interaction is the glass here.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from beamviz.accuracy.mitsuba_scene import convert
from beamviz.accuracy.reference import render_spec
from beamviz.render_cpu import CpuBackend
from beamviz.scene.prepare import prepare
from tests.reference.agreement import compare, render_beamviz
from tests.scenes import build

GLASS_FOG = {
    "film": {"width": 16, "height": 16},
    "camera": {"position": [0.6, 0.4, 3.2], "look_at": [0.0, 0.0, 0.0], "fov": 45},
    "render": {"passes": 8, "beams_per_pass": 4000, "radius": 0.04, "alpha": 0.8,
               "max_bounces": 0, "camera_depth": 1, "seed": 3},
    "light": [{"type": "point", "position": [0.2, 0.3, -0.3], "power": [6.0, 6.0, 6.0]}],
    "medium": [{"name": "fog", "type": "homogeneous", "sigma_a": [0.1, 0.1, 0.1],
                "sigma_s": [0.6, 0.45, 0.3], "g": 0.3}],
    "shape": [{"type": "box", "min": [-1.0, -1.0, -1.0], "max": [1.0, 1.0, 1.0],
               "interior": "fog", "material": {"type": "dielectric", "ior": 1.33}}],
}


def test_glass_box_of_fog_matches_mitsuba(mi):
    prepared = prepare(build(GLASS_FOG))
    # The depth that holds exactly beamviz's paths is set by hand below (see the docstring),
    # so the converter's refusal of camera paths is waived.
    spec = convert(prepared, allow_mismatch=True)
    scene = {**spec.scene, "integrator": {**spec.scene["integrator"], "max_depth": 3}}
    ref = render_spec(replace(spec, scene=scene, max_depth=3), spp=2048, seed=5)
    run, _ = render_beamviz(prepared, CpuBackend(prepared), passes=24, block=4)
    a = compare(run, ref)
    print(a.describe())
    # Measured: mean diff +1.8 to +2.0 % at z ≈ 0.85 (noise of 24 passes and 2048 spp),
    # block |z| max 1.5. Without the (n_i/n_t)² factor the mean is 1.8× too high; with F
    # ignored (always refract) +5 % at z ≈ 2.5, which only the 5 % bound catches.
    assert np.all(np.abs(a.mean_z) < 3.0), a.describe()
    assert np.all(np.abs(a.mean_rel_diff) < 0.05), a.describe()
    assert a.block_z_max < a.block_z_limit, a.describe()
