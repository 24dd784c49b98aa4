"""beamviz: a progressive photon beams previewer for light in participating media."""

__version__ = "0.1.0"
