"""The ray engine: nearest hits against Embree's own answers, for every form of input."""

from __future__ import annotations

import numpy as np

from beamviz.raycast import MISS, RayEngine
from beamviz.scene.load import load_scene
from beamviz.scene.prepare import prepare


def _embree(engine: RayEngine, origins, directions, tmax=None):
    """Embree's answers, converted the plain numpy way."""
    o = np.ascontiguousarray(origins - engine.centre, np.float32)
    d = np.ascontiguousarray(directions, np.float32)
    far = None if tmax is None else np.ascontiguousarray(np.minimum(tmax, 3e37), np.float32)
    result = engine._scene.run(o, d, output=1) if far is None \
        else engine._scene.run(o, d, dists=far, output=1)
    hit = result["geomID"] >= 0
    return (np.where(hit, result["tfar"].astype(float), np.inf),
            np.where(hit, result["primID"], MISS).astype(np.int64))


def test_intersect_matches_embree():
    engine = prepare(load_scene("scenes/caustic_box.toml")).engine
    rng = np.random.default_rng(2)
    n = 5000
    origins = engine.centre + rng.uniform(-4, 4, (n, 3))  # inside the box and out
    directions = rng.normal(size=(n, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    tmax = rng.uniform(0.0, 2.0, n)
    one = directions[:1]
    cases = [(origins, directions, None), (origins, directions, tmax),
             (origins, one, None),                                   # one direction for all
             (origins, np.broadcast_to(one, origins.shape), None),   # read-only, stride 0
             (origins[::2], directions[::2], None)]                  # strided rows
    for o, d, far in cases:
        t, tri = engine.intersect(o, d, far)
        t_ref, tri_ref = _embree(engine, o, d, far)
        assert t.dtype == np.float64 and tri.dtype == np.int64
        assert np.array_equal(t, t_ref) and np.array_equal(tri, tri_ref)
        assert np.any(tri == MISS) and np.any(tri != MISS)


def test_no_rays_and_no_triangles():
    t, tri = RayEngine(np.zeros((0, 3, 3))).intersect(np.zeros((4, 3)), np.ones((4, 3)))
    assert np.all(t == np.inf) and np.all(tri == MISS)
    engine = prepare(load_scene("scenes/caustic_box.toml")).engine
    t, tri = engine.intersect(np.zeros((0, 3)), np.zeros((0, 3)))
    assert t.shape == (0,) and tri.shape == (0,)
