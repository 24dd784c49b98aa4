"""Heterogeneous media: density grids, delta tracking, ray-marched and deep-shadow-map
transmittance."""
