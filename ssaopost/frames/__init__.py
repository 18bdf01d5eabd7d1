"""Frames, file to file: one frame, a sequence, focus over a sequence, workers.

- :mod:`ssaopost.frames.pipeline`: :func:`~ssaopost.frames.pipeline.process_file`, one frame:
  read, resolve roles and camera, AO, composite, DOF, write.
- :mod:`ssaopost.frames.sequence`: input expansion, sequence patterns, frame ranges, farm chunks.
- :mod:`ssaopost.frames.batch`: jobs and workers: :func:`~ssaopost.frames.batch.process_frames`.
- :mod:`ssaopost.frames.focus`: focus over a sequence (smoothing, keyed curves).
- :mod:`ssaopost.frames.info`: what a file holds and what ``apply`` would infer from it.
- :mod:`ssaopost.frames.debug_views`: AO and CoC as data images and previews.
- :mod:`ssaopost.frames.warmup`, :mod:`ssaopost.frames.memory`: cold start and allocator.
"""
