"""Direct light on surfaces through grid media (estimators/surface_direct.py): the shadow
rays' ray-marched optical depth, against the closed form of a constant-density grid."""

from __future__ import annotations

import copy

import numpy as np

from beamviz.camera_trace import trace_camera
from beamviz.render import Renderer
from beamviz.render_cpu import CpuBackend
from beamviz.scene.load import scene_from_dict
from beamviz.scene.prepare import prepare

SIGMA_T = 0.1  # 1/m, absorbing only, so no photon beams: the image is the direct light

# A floor under an absorbing slab of one voxel (so the march step is half a metre: a
# coarse step makes the quadrature bias of a fixed phase large), lit from above; the camera
# looks down at the floor without its rays crossing the slab.
SCENE = {
    "film": {"width": 16, "height": 16},
    "camera": {"position": [0.0, 0.8, 3.0], "look_at": [0.0, 0.0, 0.0], "fov": 30},
    "render": {"beams_per_pass": 100, "radius": 0.05, "max_bounces": 0, "seed": 4,
               "jitter": False},
    "light": [{"type": "point", "position": [0.3, 3.1, -0.2], "power": [40.0, 40.0, 40.0]}],
    "medium": [{"name": "slab", "type": "homogeneous", "sigma_a": [SIGMA_T] * 3,
                "sigma_s": [0.0] * 3, "box": {"min": [-2.0, 1.07, -2.0],
                                               "max": [2.0, 2.31, 2.0]}}],
    "shape": [{"type": "quad", "center": [0, 0, 0], "normal": [0, 1, 0], "size": [4.0, 4.0]}],
}


def _scene(folder, grid: bool):
    data = copy.deepcopy(SCENE)
    if grid:
        np.save(folder / "one.npy", np.ones((1, 1, 1), np.float32))
        data["medium"][0].update(type="grid", file="one.npy")
    return scene_from_dict(data, base_dir=folder)


def _per_pass(folder, grid: bool, passes: int) -> np.ndarray:
    prepared = prepare(_scene(folder, grid))
    renderer = Renderer(prepared, CpuBackend(prepared))
    return np.stack([renderer.run_pass(i) for i in range(1, passes + 1)])


def test_direct_light_through_a_grid_converges_to_the_closed_form(tmp_path):
    """The homogeneous twin has the exact optical depth σt·chord on every shadow ray. The
    grid's march has a random phase per pass, so its average converges to the same light,
    up to Jensen's gap E[e^{-τ̂}] - e^{-τ}: with |τ̂ - τ| ≤ 2σt·h (two box faces inside a
    step h ≤ 0.5 m) that gap is at most (2σt·h)²/2·e^{2σt·h} = 0.55 % of the light. A fixed
    phase of half a step is off by up to σt·h per face, several per cent here, every pass."""
    passes = 400
    exact = _per_pass(tmp_path, grid=False, passes=1)[0]
    grid = _per_pass(tmp_path, grid=True, passes=passes)
    lit = exact[..., 0] > 0.05 * exact[..., 0].max()
    assert lit.sum() > 150
    h = 0.5
    jensen = (2 * SIGMA_T * h) ** 2 / 2 * np.exp(2 * SIGMA_T * h)

    def within(mean: np.ndarray, se: np.ndarray) -> np.ndarray:
        return np.abs(mean - exact[lit]) < 4.5 * se + jensen * exact[lit]

    se = grid.std(axis=0, ddof=1)[lit] / np.sqrt(passes)
    assert np.all(se > 0)  # the phase really changes from pass to pass
    assert np.all(within(grid.mean(axis=0)[lit], se)), np.abs(
        grid.mean(axis=0)[lit] / exact[lit] - 1).max()
    # The fixed phase of half a step, which every pass used to take, fails the same bound
    # on nearly every lit pixel (measured: 2.2 % too bright on average, 2.5 % at most).
    prepared = prepare(_scene(tmp_path, grid=True))
    fixed = trace_camera(prepared, (0.0, 0.0), shadow_offset=0.5).surface.reshape(exact.shape)
    assert np.mean(~within(fixed[lit], se)) > 0.9


def test_direct_light_through_a_grid_is_the_same_for_the_same_seed(tmp_path):
    first, again = _per_pass(tmp_path, True, 3), _per_pass(tmp_path, True, 3)
    assert np.array_equal(first, again)
    assert not np.array_equal(first[0], first[1])  # the phases of passes 1 and 2 differ
