"""Reading and writing renders: EXR files, channel roles, camera metadata, USD cameras.

- :mod:`ssaopost.io.exr`: EXR input and output (the only module that imports OpenImageIO).
- :mod:`ssaopost.io.channels`: which channels hold colour, depth, normals and position.
- :mod:`ssaopost.io.metadata`: camera values from header attributes and JSON sidecars.
- :mod:`ssaopost.io.usd_camera`: a USD camera as a camera source.

Nothing here imports numba.
"""
