"""Diffusion of a uniform level by the exact exponential of the lattice Laplacian.

d omega / dt = nu L omega, L the fourth-order central Laplacian of the lattice (per
axis (-f[i-2] + 16 f[i-1] - 30 f[i] + 16 f[i+1] - f[i+2]) / (12 h^2)), is integrated
exactly over a step: every Fourier mode of the lattice field is multiplied by
exp(nu dt (lambda(k_x) + lambda(k_y))), with the stencil's symbol

    lambda(k) = -(1 - cos kh) (28 - 4 cos kh) / (12 h^2) = -k^2 (1 + O((kh)^4)).

So the step is unconditionally stable and costs one forward and one inverse real FFT
whatever nu dt / h^2 (explicit PSE needs sub-steps growing with it); its only error is
the stiffness-independent O(h^4) of the symbol. lambda(0) = 0 and lambda = -k^2 up to
(kh)^6: the circulation, the linear impulse and the growth 4 nu t Gamma of the angular
impulse are exact. The exact heat symbol exp(-nu k^2 dt) is not used: cut off at the
Nyquist wavenumber it is the transform of a kernel with sinc tails when
sqrt(2 nu dt) < h, which would spread round-off ringing over the whole box; the
stencil's symbol is periodic in k, so its kernel is local.

On a periodic level the transform is the whole box. On an unbounded level it is a box
around the support grown by the kernel's reach (the nodes beyond which the 1D kernel,
computed once per step, falls below the support threshold of its centre): the field
spreads that far in the step, and the periodic images of the support on a box of that
size add less than the threshold. The result replaces the level's field on the box
(the blocks it makes nonzero become active; the model's release frees the quiet ones
and books what they held).
"""

from __future__ import annotations

import math

import numpy as np
import scipy.fft

from ..lattice import support
from ..lattice.boxes import check_capacity

MACHINE_EPSILON = 2.0**-52


def lattice_symbol(k: np.ndarray, h: float) -> np.ndarray:
    """The symbol lambda(k) of the fourth-order central second difference."""
    c = np.cos(k * h)
    return -(1 - c) * (28 - 4 * c) / (12 * h * h)


class HeatKernelDiffusion:
    """Exact-in-time diffusion of ``level`` with viscosity ``viscosity`` (see the module
    docstring); ``threshold`` the relative size below which vorticity is dropped (the
    reach of the kernel), ``workers`` the FFT threads."""

    def __init__(self, level, viscosity: float, threshold: float, workers: int):
        self.level = level
        self.viscosity = float(viscosity)
        self.threshold = max(threshold, MACHINE_EPSILON)
        self.workers = workers
        self.last_substeps = 0
        self._symbols = {}

    def reach(self, dt: float) -> int:
        """Nodes beyond the support the field spreads to in a step of dt: where the 1D
        kernel exp(nu dt lambda) falls below the threshold of its centre."""
        h = self.level.h
        gaussian = math.sqrt(2 * math.log(1 / self.threshold) * 2 * self.viscosity * dt) / h
        n = 2 * scipy.fft.next_fast_len(int(2 * gaussian) + 64)
        k = 2 * np.pi * scipy.fft.rfftfreq(n, h)
        kernel = np.abs(scipy.fft.irfft(np.exp(self.viscosity * dt * lattice_symbol(k, h)), n))
        beyond = np.nonzero(kernel[:n // 2] >= self.threshold * kernel[0])[0]
        return int(beyond[-1]) + 1

    def _box(self, dt: float):
        """(i0, j0, nx, ny) of the transform: the whole periodic lattice, or the support
        grown by the reach on sides of fast FFT lengths; None without vorticity."""
        level = self.level
        bounds = self.held_nodes()
        if bounds is None or level.periodic:
            return None if bounds is None else (0, 0, *level.shape)
        d = self.reach(dt)
        check_capacity(level, bounds, d)        # CapacityError: raise domain.capacity
        i0, j0, i1, j1 = bounds
        nx = scipy.fft.next_fast_len(i1 - i0 + 2 * d, real=True)
        ny = scipy.fft.next_fast_len(j1 - j0 + 2 * d, real=True)
        i0, j0 = i0 - d - (nx - (i1 - i0 + 2 * d)) // 2, j0 - d - (ny - (j1 - j0 + 2 * d)) // 2
        i0, j0 = min(max(i0, 0), level.shape[0] - nx), min(max(j0, 0), level.shape[1] - ny)
        return i0, j0, nx, ny

    def held_nodes(self):
        """The nodes that may hold vorticity (:func:`~taichi_mr.lattice.support.held_nodes`)."""
        return support.held_nodes(self.level)

    def _symbol(self, nx: int, ny: int) -> np.ndarray:
        """lambda(k_x) + lambda(k_y) on the rfft2 modes of an nx x ny box (kept per
        shape)."""
        if (nx, ny) not in self._symbols:
            h = self.level.h
            kx = 2 * np.pi * scipy.fft.fftfreq(nx, h)
            ky = 2 * np.pi * scipy.fft.rfftfreq(ny, h)
            self._symbols[(nx, ny)] = (lattice_symbol(kx, h)[:, None]
                                       + lattice_symbol(ky, h)[None, :])
        return self._symbols[(nx, ny)]

    def step(self, dt: float) -> int:
        """Diffuse the level's vorticity over dt; returns 1 (one exact step)."""
        box = self._box(dt)
        if box is not None and dt > 0:
            i0, j0, nx, ny = box
            values = support.read_dense(self.level, i0, j0, nx, ny)
            spectrum = scipy.fft.rfft2(values, workers=self.workers)
            spectrum *= np.exp(self.viscosity * dt * self._symbol(nx, ny))
            values = scipy.fft.irfft2(spectrum, s=(nx, ny), workers=self.workers)
            support.replace_from_box(self.level, values, i0, j0)
        self.last_substeps = 1
        return 1
