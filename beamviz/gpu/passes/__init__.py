"""Raster passes: each owns its GL objects and one step of the frame."""
