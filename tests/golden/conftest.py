"""The golden tier reuses the GPU tier's fixtures (one EGL context, GL errors checked)."""

from tests.gpu.conftest import gl_ctx, gpu_ctx, parking_fbo  # noqa: F401
