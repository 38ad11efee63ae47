"""The uniform level's box solves on a box distributed by rows: the free-space or
periodic velocity and streamfunction, and the heat-kernel diffusion step.

Each is the serial solve (:mod:`taichi_mr.velocity.freespace`,
:mod:`taichi_mr.velocity.periodic`, :mod:`taichi_mr.operators.heat_kernel`) on the same box with the same spectra, its
transforms those of :class:`~.slab_fft.SlabFFT`: the results agree with the serial
ones to round-off.
"""

from __future__ import annotations

import numpy as np

from ..lattice import support
from ..operators.heat_kernel import HeatKernelDiffusion
from ..velocity.freespace import VELOCITY
from .rows import add_rows, take_rows
from .slab_fft import SlabFFT


def global_bounds(world, bounds):
    """The node range (i0, j0, i1, j1) covering every rank's ``bounds`` (each None
    when that rank holds none; None when no rank holds any)."""
    big = float(np.iinfo(np.int32).max)
    low = world.min(np.array(bounds[:2] if bounds else (big, big), dtype=float))
    high = world.max(np.array(bounds[2:] if bounds else (-1.0, -1.0), dtype=float))
    if high[0] < 0:
        return None
    return (int(low[0]), int(low[1]), int(high[0]), int(high[1]))


class Transforms:
    """The :class:`SlabFFT` of each box shape a solve has met (the newest kept)."""

    def __init__(self, world, workers: int):
        self.world = world
        self.workers = workers
        self._kept = {}

    def of(self, nx: int, ny: int, mx: int, my: int) -> SlabFFT:
        """The transform of an (nx, ny) box padded to (mx, my)."""
        key = (nx, ny, mx, my)
        if key not in self._kept:
            self._kept = {key: SlabFFT(self.world, nx, ny, mx, my, self.workers)}
        return self._kept[key]


class DistributedBoxSolver:
    """The velocity and streamfunction of the serial ``solver`` (free-space or
    periodic: its padding and its spectra) on boxes whose rows are distributed as
    :meth:`rows` says."""

    def __init__(self, world, solver, workers: int):
        self.serial = solver
        self.transforms = Transforms(world, workers)

    def transform(self, nx: int, ny: int) -> SlabFFT:
        """The distributed transform of an (nx, ny) box, padded as the serial solve does."""
        return self.transforms.of(nx, ny, *self.serial.padded_shape(nx, ny))

    def rows(self, nx: int, ny: int):
        """The :class:`~.rows.Rows` of an (nx, ny) box each rank holds."""
        return self.transform(nx, ny).rows

    def _apply(self, rows: np.ndarray, nx: int, ny: int, names) -> list:
        spectra = self.serial.kernel_spectra(nx, ny, names)
        fft = self.transform(nx, ny)
        c0, c1 = fft.columns
        spectrum = fft.forward(rows)
        return [fft.inverse(spectrum * spectra[name][:, c0:c1]) for name in names]

    def velocity(self, rows: np.ndarray, nx: int, ny: int):
        """(u, v) on this rank's box rows, from its rows of the box's vorticity."""
        return tuple(self._apply(rows, nx, ny, VELOCITY))

    def streamfunction(self, rows: np.ndarray, nx: int, ny: int) -> np.ndarray:
        """psi on this rank's box rows."""
        return self._apply(rows, nx, ny, ("psi",))[0]


class DistributedHeatKernel(HeatKernelDiffusion):
    """:class:`HeatKernelDiffusion` of a level whose rows the ranks own as ``owned()``
    (a :class:`~.rows.Rows`) says."""

    def __init__(self, level, viscosity: float, threshold: float, workers: int, world,
                 owned):
        super().__init__(level, viscosity, threshold, workers)
        self.world = world
        self.owned = owned
        self.transforms = Transforms(world, workers)

    def held_nodes(self):
        """The nodes that may hold vorticity on any rank."""
        return global_bounds(self.world, support.held_nodes(self.level))

    def step(self, dt: float) -> int:
        """Diffuse the level's vorticity over dt; returns 1 (one exact step)."""
        box = self._box(dt)
        if box is not None and dt > 0:
            i0, j0, nx, ny = box
            fft = self.transforms.of(nx, ny, nx, ny)
            first, end = self.owned().clipped(i0, i0 + nx).of(self.world.rank)
            mine = support.read_dense(self.level, first, j0, end - first, ny) \
                if end > first else np.zeros((0, ny))
            spectrum = fft.forward(add_rows(self.world, mine, first - i0, fft.rows))
            c0, c1 = fft.columns
            spectrum *= np.exp(self.viscosity * dt * self._symbol(nx, ny)[:, c0:c1])
            values = take_rows(self.world, fft.inverse(spectrum), fft.rows, first - i0,
                               end - i0)
            if end > first:
                support.replace_from_box(self.level, values, first, j0)
        self.last_substeps = 1
        return 1
