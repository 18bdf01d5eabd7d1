"""Private numba kernels. The only package that imports numba.

Every kernel is called from a public wrapper in :mod:`ssaopost` that validates inputs, applies the
dtype policy (float32 images, float64 accumulators) and preallocates outputs. Kernels receive
plain arrays and scalars only, never settings objects.
"""
