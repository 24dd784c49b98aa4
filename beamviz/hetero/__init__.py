"""Render-time transmittance maps of grid media: the CPU reference's ray-marched optical
depth tables, the GPU's progressive deep shadow map of the camera rays, and the light-space
maps for surface lighting. The media's physics lives below: the density grids in
`scene.density`, delta tracking and ray marching in `shoot.tracking`."""
