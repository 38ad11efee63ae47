"""Dense boxes of nodes kept between steps, where the kernels that fill and read them run.

Scatters and gathers of a level's particles go through dense boxes over the nodes they
reach (the remesh, the PSE's sources). On the CPU a box is a NumPy array (zeroed by a
memset, ten times faster than a Taichi fill); on a GPU it is a Taichi ndarray, which
lives on the device, so that no step copies it to the host and back (a NumPy array
passed to a CUDA kernel is copied both ways at every launch). A box keeps its array
while its shape holds, and is zeroed for every use.
"""


import numpy as np
import taichi as ti

from ..backend import ensure_initialized

_NUMPY = {ti.f64: np.float64, ti.f32: np.float32, ti.u8: np.uint8, ti.i32: np.int32}


class KeptBox:
    """An array of one Taichi dtype, reallocated only when the shape asked for changes."""

    def __init__(self, dtype):
        self.dtype = dtype
        self.array = None

    def zeroed(self, shape):
        """The kept array, of ``shape``, set to zero."""
        shape = tuple(int(n) for n in shape)
        if self.array is None or tuple(self.array.shape) != shape:
            if ensure_initialized().arch == "cpu":
                self.array = np.zeros(shape, dtype=_NUMPY[self.dtype])
                return self.array
            self.array = ti.ndarray(self.dtype, shape)
        self.array.fill(0)
        return self.array
