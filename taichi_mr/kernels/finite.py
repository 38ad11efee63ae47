"""A NaN/Inf test that survives Taichi's fast-math (which folds ``x != x`` away)."""

import taichi as ti


@ti.func
def is_finite(x):
    """True unless x is NaN or infinite: the exponent bits of its f64 value are not all set."""
    bits = ti.bit_cast(ti.cast(x, ti.f64), ti.u64)
    return (bits >> 52) & 0x7FF != 0x7FF
