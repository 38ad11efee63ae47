"""The real 2D FFT of a box distributed by rows, zero-padded, with mpi4py-fft's
transposes.

A box of nx x ny nodes, its rows cut evenly over the ranks, is transformed as the
serial free-space solver does it (:mod:`taichi_mr.velocity.freespace`), pruned to the
box: a real FFT of each held row padded to ``my`` columns, mpi4py-fft's global
redistribution (a :class:`mpi4py_fft.pencil.Transfer` between a row pencil and a
column pencil), then the column FFTs of length ``mx`` on the held spectral columns.
The inverse runs the other way and returns the held rows of the box. On one rank the
transposes are the identity and mpi4py-fft is not needed.
"""

from __future__ import annotations

import numpy as np
import scipy.fft as sfft

from .rows import Rows


class SlabFFT:
    """The transform of an (nx, ny) box padded to (mx, my), for ``world``'s ranks:
    ``rows`` (the box rows each rank holds) and ``columns`` (the spectral columns
    [c0, c1) of this rank)."""

    def __init__(self, world, nx: int, ny: int, mx: int, my: int, workers: int = 1):
        self.world = world
        self.shape = (nx, ny, mx, my)
        self.workers = workers
        spectral = (nx, my // 2 + 1)
        if world.size == 1:
            self.rows = Rows((0, nx))
            self.columns = (0, spectral[1])
            self._transfer = None
            return
        from mpi4py_fft.pencil import Pencil, Subcomm
        by_rows = Pencil(Subcomm(world.comm, [0, 1]), spectral, axis=1)
        by_columns = by_rows.pencil(0)
        self._transfer = by_rows.transfer(by_columns, np.complex128)
        self._row_shape, self._column_shape = by_rows.subshape, by_columns.subshape
        self.rows = Rows(tuple(world.gather(int(by_rows.substart[0]))) + (nx,))
        c0 = by_columns.substart[1]
        self.columns = (c0, c0 + self._column_shape[1])
        # bytes this rank sends in a redistribution: its rows' values in the other
        # ranks' columns (forward), its columns' values in the other ranks' rows (back)
        self._sent_bytes = (16 * self._row_shape[0] * (spectral[1] - self._column_shape[1]),
                            16 * (nx - self._row_shape[0]) * self._column_shape[1])

    def forward(self, rows: np.ndarray) -> np.ndarray:
        """The spectrum (mx, c1 - c0) of this rank's columns, from its box rows."""
        nx, ny, mx, my = self.shape
        padded = np.zeros((len(rows), my))
        padded[:, :ny] = rows
        spectrum = sfft.rfft(padded, axis=1, workers=self.workers)
        out = np.zeros((mx, self.columns[1] - self.columns[0]), complex)
        if self._transfer is None:
            out[:nx] = spectrum
        else:
            held = np.empty(self._column_shape, complex)
            self._transfer.forward(spectrum, held)
            self.world.sent["transpose"] += self._sent_bytes[0]
            out[:nx] = held
        return sfft.fft(out, axis=0, overwrite_x=True, workers=self.workers)

    def inverse(self, spectrum: np.ndarray) -> np.ndarray:
        """This rank's box rows (n, ny) of the inverse of a spectrum of its columns
        (overwritten)."""
        nx, ny, mx, my = self.shape
        columns = sfft.ifft(spectrum, axis=0, overwrite_x=True, workers=self.workers)[:nx]
        if self._transfer is None:
            rows = columns
        else:
            rows = np.empty(self._row_shape, complex)
            self._transfer.backward(np.ascontiguousarray(columns), rows)
            self.world.sent["transpose"] += self._sent_bytes[1]
        return sfft.irfft(rows, n=my, axis=1, workers=self.workers)[:, :ny]
