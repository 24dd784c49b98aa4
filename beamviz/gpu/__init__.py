"""GPU half of beamviz: GL contexts, the GLSL shader library, the buffer layouts shared with
the shaders, and the raster passes (`passes/`: camera media, surfaces, beams, points,
surface photons) that `render_gpu.GpuBackend` runs each pass.

Nothing here is imported by the CPU half (``scene/``, ``shoot/``, ``estimators/``), so those
packages test anywhere; ``context`` is the only module that creates GL contexts.
"""
