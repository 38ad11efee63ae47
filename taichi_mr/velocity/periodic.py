"""Spectral Poisson solve on a doubly periodic lattice.

psi^ = omega^ / |k|^2 for k != 0 (the mean vorticity, which a periodic box cannot
carry, is dropped), u = d psi / dy, v = -d psi / dx, Nyquist derivatives set to zero.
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

    def padded_shape(self, nx: int, ny: int) -> tuple:
        return (nx, ny)

    def workspace(self, nx: int, ny: int) -> np.ndarray:
        return np.zeros((nx, ny))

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

    def velocity(self, work: np.ndarray, nx: int, ny: int):
        _, mu, mv = self._multipliers(nx, ny)
        what = sfft.rfft2(work, workers=self.workers)
        u = sfft.irfft2(what * mu, s=work.shape, workers=self.workers)
        v = sfft.irfft2(what * mv, s=work.shape, workers=self.workers)
        return u, v

    def streamfunction(self, work: np.ndarray, nx: int, ny: int) -> np.ndarray:
        inv, _, _ = self._multipliers(nx, ny)
        what = sfft.rfft2(work, workers=self.workers)
        return sfft.irfft2(what * inv, s=work.shape, workers=self.workers)
