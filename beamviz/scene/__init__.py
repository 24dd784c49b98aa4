"""The scene layer: what a scene file says (`model`), reading and checking it (`load`),
turning shapes into triangles (`geometry`) and deriving every render-time value once
(`prepare`). Everything above it (the shooter, both backends, the viewer) reads a
`PreparedScene`; nothing here imports from above.
"""
