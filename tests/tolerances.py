"""Named tolerances. fastmath lets LLVM reorder float additions, so kernels and the references
agree to float32 rounding, not bit for bit."""

KERNEL_RTOL = 1e-4
KERNEL_ATOL = 1e-5
#: The hemisphere estimate compares depths; a sample sitting within float rounding of a surface
#: can flip between kernel and reference, changing AO by 1/N at a few pixels.
HEMISPHERE_FLIP_FRACTION = 0.02
