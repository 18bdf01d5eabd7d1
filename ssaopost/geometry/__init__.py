"""What a frame's pixels mean in camera space: the camera, depth, normals and their spaces.

- :mod:`ssaopost.geometry.camera`: the pinhole camera model and depth linearisation.
- :mod:`ssaopost.geometry.normals`: the normal policy (keep, repair or rebuild from depth).
- :mod:`ssaopost.geometry.spaces`: the normal space and depth kind, inferred from the frame.
"""
