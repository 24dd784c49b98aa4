"""GPU half of beamviz: GL contexts, the GLSL shader library and (later) the raster passes.

Nothing here is imported by the CPU half (``scene/``, ``shoot/``, ``estimators/``), so those
packages test anywhere; ``context`` is the only module that creates GL contexts.
"""
