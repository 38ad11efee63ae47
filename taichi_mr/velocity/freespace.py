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
(three quarters of the work of full 2D transforms). The padded row input, the padded
spectrum and the spectral product are kept between calls and transformed in place
(``overwrite_x``): arrays of the padded size are not allocated anew, whose fresh pages
the operating system would have to fault in and zero at every solve.

The lattice kernels serve every box whose diagonal is below L, so one L serves many
box shapes: L is rounded up on the box-size ladder (:func:`box_size`), and the
kernels of that L are computed once, at offsets 0 .. L/h per axis (one quadrant: G_L
is even in x and y, so psi is even-even, u odd in y and v odd in x) by type-1 cosine
and sine transforms of G_L^ on the quadrant of a grid of period P >= 2 L / h + 2,
half the work of the full inverse transform. A new box shape under the same L then
costs the forward transforms of its padded kernels only, each when first asked for
(two for the velocity; the streamfunction's for diagnostics).
"""

from __future__ import annotations

from collections import OrderedDict

import numpy as np
import scipy.fft as sfft
from scipy.special import j0, j1


def box_size(nodes: int) -> int:
    """Round a box side up on a coarse ladder (multiples of 64, then steps of about a
    eighth of the size), so that a moving support reuses a few cached FFT kernels."""
    nodes = int(nodes)          # velocity_at passes NumPy integers
    step = max(64, (1 << max(nodes - 1, 1).bit_length()) // 8)
    return -(-nodes // step) * step


def truncated_green_hat(k: np.ndarray, L: float) -> np.ndarray:
    """Fourier transform of the 2D Green's function truncated at radius L."""
    k = np.asarray(k, dtype=float)
    out = np.empty_like(k)
    small = k * L < 1e-6
    ks = k[~small]
    out[~small] = (1 - j0(ks * L)) / ks**2 - L * np.log(L) * j1(ks * L) / ks
    out[small] = L**2 * (1 - 2 * np.log(L)) / 4
    return out


def quadrant_kernels(h: float, span: int, workers: int = 1) -> dict:
    """The lattice kernels of G_L, L = span h, at offsets (a, b), 0 <= a, b <= span:
    "psi" (even in both), "u" = d psi/dy (odd in b) and "v" = -d psi/dx (odd in a),
    each (span + 1, span + 1): the inverse DFT of G_L^ (and of i ky G_L^, -i kx G_L^)
    on a periodic grid of even period P >= 2 span + 2, by type-1 cosine and sine
    transforms of its quadrant (the Nyquist derivatives set to zero)."""
    half = sfft.next_fast_len(span + 1, real=True)
    period = 2 * half
    k = 2 * np.pi * np.arange(half + 1) / (period * h)
    L = span * h
    ghat = truncated_green_hat(np.hypot(k[:, None], k[None, :]), L)
    scale = 1.0 / period**2

    def odd(values, axis):
        """sum_m i k_m values_m e^{2 pi i m n / P} along ``axis`` over m in (-P/2, P/2]:
        -2 sum_{m=1}^{P/2-1} k_m values_m sin(2 pi m n / P), n = 0 .. P/2."""
        inner = [slice(None)] * 2
        inner[axis] = slice(1, half)
        weights = k[1:half].reshape((-1, 1) if axis == 0 else (1, -1))
        out = np.zeros(values.shape)
        target = [slice(None)] * 2
        target[axis] = slice(1, half)
        out[tuple(target)] = -sfft.dst(weights * values[tuple(inner)], type=1, axis=axis,
                                       workers=workers)
        return out

    def even(values, axis):
        return sfft.dct(values, type=1, axis=axis, workers=workers)

    n = span + 1
    return {
        "psi": scale * even(even(ghat, 0), 1)[:n, :n],
        "u": scale * even(odd(ghat, 1), 0)[:n, :n],
        "v": -scale * odd(even(ghat, 1), 0)[:n, :n],
    }


VELOCITY = ("u", "v")
PARITY = {"psi": (1, 1), "u": (1, -1), "v": (-1, 1)}    # per axis: even 1, odd -1
_KERNEL_CACHE: OrderedDict = OrderedDict()
_QUADRANT_CACHE: OrderedDict = OrderedDict()
QUADRANT_CACHE_BYTES = 256 * 2**20      # kept quadrants; the newest is always kept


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
        """Precompute the velocity kernels of a box shape (or find them in the cache)."""
        self.kernel_spectra(nx, ny, VELOCITY)

    def kernel_spectra(self, nx: int, ny: int, names) -> dict:
        """The padded kernel spectra of a box shape: a cached dict holding at least
        ``names`` (each spectrum is transformed when first asked for: a run without
        streamfunction diagnostics never transforms "psi")."""
        key = (self.h, nx, ny)
        kernels = self._cache.setdefault(key, {})
        self._cache.move_to_end(key)
        missing = [name for name in names if name not in kernels]
        if missing:
            quadrants = self._quadrants(box_size(np.ceil(1.0001 * np.hypot(nx, ny))))
            mx, my = self.padded_shape(nx, ny)
            for name in missing:
                # offsets 0 .. n-1 at indices 0 .. n-1, offsets -(n-1) .. -1 at the end
                px, py = PARITY[name]
                q = quadrants[name][:nx, :ny]
                small = np.zeros((mx, my))
                small[:nx, :ny] = q
                small[:nx, my - ny + 1:] = py * q[:, :0:-1]
                small[mx - nx + 1:, :ny] = px * q[:0:-1]
                small[mx - nx + 1:, my - ny + 1:] = px * py * q[:0:-1, :0:-1]
                kernels[name] = sfft.rfft2(small, workers=self.workers)
        if len(self._cache) > self._cache_size:
            self._cache.popitem(last=False)
        return kernels

    def _quadrants(self, span: int) -> dict:
        """:func:`quadrant_kernels` of this spacing and ``span`` (cached)."""
        key = (self.h, span)
        if key in _QUADRANT_CACHE:
            _QUADRANT_CACHE.move_to_end(key)
            return _QUADRANT_CACHE[key]
        quadrants = _QUADRANT_CACHE[key] = quadrant_kernels(self.h, span, self.workers)
        while (len(_QUADRANT_CACHE) > 1 and QUADRANT_CACHE_BYTES
               < sum(q.nbytes for kept in _QUADRANT_CACHE.values() for q in kept.values())):
            _QUADRANT_CACHE.popitem(last=False)
        return quadrants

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
        kernels = self.kernel_spectra(nx, ny, VELOCITY)
        what = self._forward(work, nx, ny)
        return (self._inverse(what, kernels["u"], nx, ny),
                self._inverse(what, kernels["v"], nx, ny))

    def streamfunction(self, work: np.ndarray, nx: int, ny: int) -> np.ndarray:
        """psi for the box vorticity ``work`` (nx, ny): an array whose [:nx, :ny] is the box."""
        kernels = self.kernel_spectra(nx, ny, ("psi",))
        return self._inverse(self._forward(work, nx, ny), kernels["psi"], nx, ny)


def free_space_energy(values: np.ndarray, h: float) -> float:
    """E = 1/2 int psi omega of the vorticity ``values`` on a box of spacing ``h`` in
    free space (0 for an empty box)."""
    if values.size == 0:
        return 0.0
    nx, ny = values.shape
    solver = FreeSpaceSolver(h)
    work = solver.workspace(nx, ny)
    work[:] = values
    psi = solver.streamfunction(work, nx, ny)[:nx, :ny]
    return 0.5 * float((psi * values).sum()) * h**2
