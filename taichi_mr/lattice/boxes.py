"""Dense boxes of nodes kept between steps, where the kernels that fill and read them run.

Scatters and gathers of a level's particles go through dense boxes over the nodes they
reach (the remesh, the PSE's sources). On the CPU a box is a NumPy array (zeroed by a
memset, ten times faster than a Taichi fill); on a GPU it is a Taichi ndarray, which
lives on the device, so that no step copies it to the host and back (a NumPy array
passed to a CUDA kernel is copied both ways at every launch). A box keeps its array
while its shape holds, and is zeroed for every use.
"""

import math

import numpy as np
import taichi as ti

from ..backend import ensure_initialized
from ..errors import CapacityError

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


def margin_for(speed: float, dt: float, h: float, kernel_support: int, split: bool = False,
               granularity: int = 1, least: int = 0) -> int:
    """Box margin (nodes of spacing h) that holds every stage position of a step of dt
    at ``speed`` and the remeshing stencils there (for the split scheme also those of
    its second x sweep, which reads velocity past the first's remesh): a multiple of
    ``granularity`` nodes (a level's block, or 2), at least ``least``."""
    travel = 1.5 * speed * dt / h if math.isfinite(speed) else 0.0
    needed = math.ceil(travel) + kernel_support + 2
    if split:
        needed += kernel_support
    return max(least, -(-needed // granularity) * granularity)


def check_capacity(level, bounds, margin: int) -> None:
    """CapacityError unless the node rectangle ``bounds`` = (i0, j0, i1, j1) and a
    ``margin`` around it lie inside the level's index range."""
    i0, j0, i1, j1 = bounds
    nx, ny = level.shape
    if i0 - margin < 0 or j0 - margin < 0 or i1 + margin > nx or j1 + margin > ny:
        raise CapacityError(
            f"the vorticity reached the edge of the lattice's index range "
            f"(domain.capacity = {nx} nodes per axis, h = {level.h:g}); raise "
            "domain.capacity.")
