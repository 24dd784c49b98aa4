"""Ray workers with their own EGL contexts (beamviz/cluster.py): the merged image is the one
process's GPU image, and a worker that cannot make a context is reported in one line while
the others go on."""

from __future__ import annotations

from beamviz.cluster import ClusterRender
from beamviz.scene.prepare import prepare
from tests.unit.test_cluster import max_relative_difference, one_process, tiny_scene

# GLVND finds no EGL vendor library through this, so that worker's context fails for real.
NO_EGL = {"__EGL_VENDOR_LIBRARY_FILENAMES": "/nonexistent/egl_vendor.json"}


def test_gpu_workers_merge_to_the_single_process_image(gl_ctx, ray_session, caplog) -> None:
    scene = tiny_scene()
    cluster = ClusterRender(scene, prepare(scene), backend="gpu", estimator="bb1d",
                            workers=3, range_passes=2, worker_env=[NO_EGL])
    try:
        assert len(cluster.workers) == 2
        assert cluster.run(6) == 6
        image = cluster.image
    finally:
        cluster.close()
    (line,) = [r.getMessage() for r in caplog.records if "cannot render" in r.getMessage()]
    assert line.startswith("worker 1 on ") and "no headless OpenGL" in line and "\n" not in line
    assert image.max() > 0
    assert max_relative_difference(image, one_process(scene, 6, "gpu")) <= 1e-9
