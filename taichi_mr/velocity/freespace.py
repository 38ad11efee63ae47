"""Unbounded (free-space) Poisson solve on a lattice box by zero-padded FFT convolution.

The streamfunction of -Laplace(psi) = omega in the plane is psi = G * omega with
G(x) = -log|x| / (2 pi). For vorticity supported in a box of nx x ny nodes only
separations |x| < L = diagonal of the box matter, so G may be replaced by the
truncated kernel G_L = G 1_{|x| < L}, whose Fourier transform is smooth and known in
closed form (Vico, Greengard & Ferrando 2016, J. Comput. Phys. 323:191-203):

    G_L^(k) = (1 - J0(kL)) / k^2 - L log(L) J1(kL) / k,   G_L^(0) = L^2 (1 - 2 log L) / 4.

Sampling G_L^ on a periodic grid of period P > L + box size and transforming back
gives the lattice kernel (spectrally accurate for smooth vorticity: the quadrature
converges like the Fourier transform of omega decays). That kernel, and its spectral
derivatives for the velocity u = d psi/dy, v = -d psi/dx, are then applied by Hockney
and Eastwood's zero-padded convolution on a grid of about 2 nx x 2 ny, with the
transforms pruned to the nonzero rows of the input and the wanted rows of the output
(three quarters of the work of full 2D transforms). Kernels are precomputed once per
box shape and cached. The padded row input, the padded spectrum and the spectral
product are kept between calls and transformed in place (``overwrite_x``): arrays of
the padded size are not allocated anew, whose fresh pages the operating system would
have to fault in and zero at every solve.
"""

from __future__ import annotations

from collections import OrderedDict

import numpy as np
import scipy.fft as sfft
from scipy.special import j0, j1


def truncated_green_hat(k: np.ndarray, L: float) -> np.ndarray:
    """Fourier transform of the 2D Green's function truncated at radius L."""
    k = np.asarray(k, dtype=float)
    out = np.empty_like(k)
    small = k * L < 1e-6
    ks = k[~small]
    out[~small] = (1 - j0(ks * L)) / ks**2 - L * np.log(L) * j1(ks * L) / ks
    out[small] = L**2 * (1 - 2 * np.log(L)) / 4
    return out


_KERNEL_CACHE: OrderedDict = OrderedDict()


class FreeSpaceSolver:
    """Free-space velocity and streamfunction on boxes of lattice spacing ``h``.

    The precomputed kernels are shared by all solvers of the process (keyed by spacing
    and box shape; the ``cache_size`` most recent are kept).
    """

    name = "freespace"
    domain = "unbounded"

    def __init__(self, h: float, workers: int = 1, cache_size: int = 4):
        self.h = float(h)
        self.workers = workers
        self._cache = _KERNEL_CACHE
        self._cache_size = cache_size
        self._work = None
        self._buffers = None

    def padded_shape(self, nx: int, ny: int) -> tuple:
        """Shape of the zero-padded work array for a box of nx x ny nodes."""
        return (sfft.next_fast_len(2 * nx - 1, real=True),
                sfft.next_fast_len(2 * ny - 1, real=True))

    def workspace(self, nx: int, ny: int) -> np.ndarray:
        """A zeroed, C-contiguous (nx, ny) array for the box's vorticity (reused between
        calls): the zero padding is left to the pruned transforms."""
        shape = (nx, ny)
        if self._work is None or self._work.shape != shape:
            self._work = np.zeros(shape)
        else:
            self._work.fill(0.0)
        return self._work

    def prepare(self, nx: int, ny: int) -> None:
        """Precompute the kernels of a box shape (or find them in the cache)."""
        self._kernels(nx, ny)

    def _kernels(self, nx: int, ny: int) -> dict:
        key = (self.h, nx, ny)
        if key in self._cache:
            self._cache.move_to_end(key)
            return self._cache[key]
        h = self.h
        L = 1.0001 * h * np.hypot(nx, ny)
        span = int(np.ceil(L / h))
        px = sfft.next_fast_len(nx + span + 2, real=True)
        py = sfft.next_fast_len(ny + span + 2, real=True)
        kx = 2 * np.pi * sfft.fftfreq(px, d=h)[:, None]
        ky = 2 * np.pi * sfft.rfftfreq(py, d=h)[None, :]
        ghat = truncated_green_hat(np.hypot(kx, ky), L)
        ikx = 1j * kx
        iky = 1j * ky
        if px % 2 == 0:
            ikx[px // 2] = 0.0          # no Nyquist derivative
        if py % 2 == 0:
            iky[:, -1] = 0.0
        spatial = {
            "psi": sfft.irfft2(ghat, s=(px, py), workers=self.workers),
            "u": sfft.irfft2(iky * ghat, s=(px, py), workers=self.workers),
            "v": sfft.irfft2(-ikx * ghat, s=(px, py), workers=self.workers),
        }
        mx, my = self.padded_shape(nx, ny)
        ix = np.r_[0:nx, mx - nx + 1:mx]     # offsets 0..nx-1 and -(nx-1)..-1
        sx = np.r_[0:nx, px - nx + 1:px]
        iy = np.r_[0:ny, my - ny + 1:my]
        sy = np.r_[0:ny, py - ny + 1:py]
        kernels = {}
        for name, g in spatial.items():
            small = np.zeros((mx, my))
            small[np.ix_(ix, iy)] = g[np.ix_(sx, sy)]
            kernels[name] = sfft.rfft2(small, workers=self.workers)
        self._cache[key] = kernels
        if len(self._cache) > self._cache_size:
            self._cache.popitem(last=False)
        return kernels

    def _kept(self, nx: int, ny: int):
        """The kept arrays of a box shape: the box rows padded with zero columns
        (nx, my), the padded spectrum and the spectral product (mx, my // 2 + 1)."""
        if self._buffers is None or self._buffers[0] != (nx, ny):
            mx, my = self.padded_shape(nx, ny)
            self._buffers = ((nx, ny), np.zeros((nx, my)),
                             np.zeros((mx, my // 2 + 1), complex),
                             np.zeros((mx, my // 2 + 1), complex))
        return self._buffers[1:]

    def _forward(self, work: np.ndarray, nx: int, ny: int) -> np.ndarray:
        """rfft2 of the zero-padded box, pruned: the padding rows and columns are zeros,
        so the row transforms run on the nx box rows only. Returns the kept spectrum."""
        rows, spectrum, _ = self._kept(nx, ny)
        rows[:, :ny] = work
        spectrum[:nx] = sfft.rfft(rows, axis=1, workers=self.workers)
        spectrum[nx:] = 0.0
        sfft.fft(spectrum, axis=0, overwrite_x=True, workers=self.workers)
        return spectrum

    def _inverse(self, spectrum: np.ndarray, kernel: np.ndarray, nx: int,
                 ny: int) -> np.ndarray:
        """irfft2 of spectrum * kernel, pruned to the box rows: an (nx, my) array whose
        [:, :ny] is the box."""
        rows, _, product = self._kept(nx, ny)
        np.multiply(spectrum, kernel, out=product)
        sfft.ifft(product, axis=0, overwrite_x=True, workers=self.workers)
        return sfft.irfft(product[:nx], n=rows.shape[1], axis=1, workers=self.workers)

    def velocity(self, work: np.ndarray, nx: int, ny: int):
        """(u, v) for the box vorticity ``work`` (nx, ny): arrays whose [:nx, :ny] is the box."""
        kernels = self._kernels(nx, ny)
        what = self._forward(work, nx, ny)
        return (self._inverse(what, kernels["u"], nx, ny),
                self._inverse(what, kernels["v"], nx, ny))

    def streamfunction(self, work: np.ndarray, nx: int, ny: int) -> np.ndarray:
        """psi for the box vorticity ``work`` (nx, ny): an array whose [:nx, :ny] is the box."""
        kernels = self._kernels(nx, ny)
        return self._inverse(self._forward(work, nx, ny), kernels["psi"], nx, ny)
