"""The scene layer: what a scene file says (`model`), its keys, kinds and ranges declared
once for the loader and the JSON Schema (`schema`), reading and checking it (`load`),
converting a Mitsuba 3 scene into one (`mitsuba_import`), turning shapes into triangles
(`geometry`) and deriving every render-time value once (`prepare`). Everything above it
(the shooter, both backends, the viewer) reads a `PreparedScene`; nothing here imports from
above.
"""
