"""Spectral Poisson solve on a doubly periodic lattice.

psi^ = omega^ / |k|^2 for k != 0 (the mean vorticity, which a periodic box cannot
carry, is dropped), u = d psi / dy, v = -d psi / dx, Nyquist derivatives set to zero.
The work array and the spectral product are kept between calls (the inverse transforms
run in place in the product), so that no array of the lattice's size has its pages
faulted in anew at every solve.
"""

from __future__ import annotations

import numpy as np
import scipy.fft as sfft


class PeriodicSolver:
    """Spectral velocity and streamfunction on an nx x ny periodic lattice."""

    name = "periodic"
    domain = "periodic"

    def __init__(self, h: float, workers: int = 1):
        self.h = float(h)
        self.workers = workers
        self._cache = {}
        self._work = None
        self._product = None

    def padded_shape(self, nx: int, ny: int) -> tuple:
        return (nx, ny)

    def workspace(self, nx: int, ny: int) -> np.ndarray:
        """A zeroed (nx, ny) array for the lattice's vorticity (reused between calls)."""
        if self._work is None or self._work.shape != (nx, ny):
            self._work = np.zeros((nx, ny))
        else:
            self._work.fill(0.0)
        return self._work

    def prepare(self, nx: int, ny: int) -> None:
        """Precompute the spectral multipliers of a lattice shape (or find them cached)."""
        self._multipliers(nx, ny)

    def _multipliers(self, nx: int, ny: int):
        if (nx, ny) not in self._cache:
            kx = 2 * np.pi * sfft.fftfreq(nx, d=self.h)[:, None]
            ky = 2 * np.pi * sfft.rfftfreq(ny, d=self.h)[None, :]
            k2 = kx**2 + ky**2
            inv = np.divide(1.0, k2, out=np.zeros_like(k2), where=k2 > 0)
            ikx = 1j * kx * np.ones_like(ky)
            iky = 1j * ky * np.ones_like(kx)
            if nx % 2 == 0:
                ikx[nx // 2] = 0.0
            if ny % 2 == 0:
                iky[:, -1] = 0.0
            self._cache[(nx, ny)] = (inv, iky * inv, -ikx * inv)
        return self._cache[(nx, ny)]

    def kernel_spectra(self, nx: int, ny: int, names) -> dict:
        """The spectral multipliers ``names`` ("psi", "u", "v") of a lattice shape on
        its rfft2 modes (those of the free-space solver's interface)."""
        inv, mu, mv = self._multipliers(nx, ny)
        return {name: m for name, m in (("psi", inv), ("u", mu), ("v", mv)) if name in names}

    def _inverse(self, what: np.ndarray, multiplier: np.ndarray, shape) -> np.ndarray:
        """irfft2 of what * multiplier, through the kept product array."""
        if self._product is None or self._product.shape != what.shape:
            self._product = np.empty_like(what)
        np.multiply(what, multiplier, out=self._product)
        return sfft.irfft2(self._product, s=shape, overwrite_x=True, workers=self.workers)

    def velocity(self, work: np.ndarray, nx: int, ny: int):
        """(u, v) on the lattice for the vorticity ``work`` (nx, ny)."""
        _, mu, mv = self._multipliers(nx, ny)
        what = sfft.rfft2(work, workers=self.workers)
        return self._inverse(what, mu, work.shape), self._inverse(what, mv, work.shape)

    def streamfunction(self, work: np.ndarray, nx: int, ny: int) -> np.ndarray:
        """psi on the lattice for the vorticity ``work`` (nx, ny)."""
        inv, _, _ = self._multipliers(nx, ny)
        return self._inverse(sfft.rfft2(work, workers=self.workers), inv, work.shape)
