"""Tests of beamviz.gpu.targets: what CameraTextures uploads is the camera walk's optical
depth at its used boundaries, computed here from the whole walk."""

from __future__ import annotations

import dataclasses

import moderngl
import numpy as np

from beamviz.camera_trace import trace_camera
from beamviz.gpu.targets import CameraTextures
from beamviz.resources import data_folder
from beamviz.scene.load import load_scene
from beamviz.scene.model import Film
from beamviz.scene.prepare import prepare


def test_depth_layers_are_the_walks_optical_depth(gpu_ctx: moderngl.Context) -> None:
    scene = load_scene(data_folder("scenes") / "spotlight_fog.toml")
    prepared = prepare(dataclasses.replace(scene, film=Film(24, 16)))
    walk = trace_camera(prepared, (0.1, -0.2)).walk
    sigma_t = prepared.media.sigma_t_uniform
    textures = CameraTextures(gpu_ctx, 24, 16)
    try:
        textures.upload(walk, sigma_t)
        layers = textures.layers
        assert 1 < layers < walk.boundary_t.shape[1]  # some crossings unused: the prefix case
        got = np.frombuffer(textures.depth_layers.read(), np.float32)
        got = got.reshape(layers, 16, 24, 4)[:, ::-1].transpose(1, 2, 0, 3).reshape(-1, layers, 4)
    finally:
        textures.release()
    expected_t = walk.boundary_t[:, :layers]
    expected_tau = walk.cumulative_depth(sigma_t)[:, :layers]  # over every crossing
    np.testing.assert_array_equal(got[..., 0], expected_t.astype(np.float32))
    np.testing.assert_array_equal(got[..., 1:], expected_tau.astype(np.float32))
    assert expected_tau.max() > 0
