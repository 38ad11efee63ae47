"""Diffusion of a uniform level by the exact heat kernel, one FFT pair a step.

d omega / dt = nu lap omega over dt multiplies every Fourier mode of the lattice field
by exp(-nu |k|^2 dt): the exact solution of the continuous heat equation for the
field's trigonometric interpolant, unconditionally stable, at the cost of one forward
and one inverse transform whatever nu dt / h^2 (explicit PSE needs sub-steps growing
with it). The mode k = 0 is untouched, so the circulation is kept to round-off.

On a periodic level the transform is the whole box. On an unbounded level it is a box
around the support grown by the heat kernel's reach, d = sigma sqrt(2 ln(1 / eps))
with sigma^2 = 2 nu dt and eps the support threshold (beyond d the Gaussian is below
eps of its centre): the field spreads that far in the step, and the periodic images
of the support on a box of that size lie at least d away from every node of it, so
they add less than eps. The result replaces the level's field on the box (the blocks
it makes nonzero become active; the model's release frees the quiet ones and books
what they held).
"""

from __future__ import annotations

import math

import numpy as np
import scipy.fft

from ..lattice import support
from ..lattice.boxes import check_capacity

MACHINE_EPSILON = 2.0**-52


class HeatKernelDiffusion:
    """Exact heat-kernel diffusion of ``level`` with viscosity ``viscosity`` (see the
    module docstring); ``threshold`` the relative size below which vorticity is
    dropped (the reach of the kernel), ``workers`` the FFT threads."""

    def __init__(self, level, viscosity: float, threshold: float, workers: int):
        self.level = level
        self.viscosity = float(viscosity)
        self.reach_factor = math.sqrt(2 * math.log(1 / max(threshold, MACHINE_EPSILON)))
        self.workers = workers
        self.last_substeps = 0
        self._wavenumbers = {}

    def reach(self, dt: float) -> int:
        """Nodes beyond the support the field spreads to in a step of dt."""
        sigma = math.sqrt(2 * self.viscosity * dt)
        return math.ceil(self.reach_factor * sigma / self.level.h)

    def _box(self, dt: float):
        """(i0, j0, nx, ny) of the transform: the whole periodic lattice, or the support
        grown by the reach on sides of fast FFT lengths; None without vorticity."""
        level = self.level
        bounds = support.held_nodes(level)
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

    def _squared_wavenumbers(self, nx: int, ny: int) -> np.ndarray:
        """|k|^2 on the rfft2 modes of an nx x ny box of spacing h (kept per shape)."""
        if (nx, ny) not in self._wavenumbers:
            h = self.level.h
            kx = 2 * np.pi * scipy.fft.fftfreq(nx, h)
            ky = 2 * np.pi * scipy.fft.rfftfreq(ny, h)
            self._wavenumbers[(nx, ny)] = kx[:, None] ** 2 + ky[None, :] ** 2
        return self._wavenumbers[(nx, ny)]

    def step(self, dt: float) -> int:
        """Diffuse the level's vorticity over dt; returns 1 (one exact step)."""
        box = self._box(dt)
        if box is not None and dt > 0:
            i0, j0, nx, ny = box
            values = support.read_dense(self.level, i0, j0, nx, ny)
            spectrum = scipy.fft.rfft2(values, workers=self.workers)
            spectrum *= np.exp(-self.viscosity * dt * self._squared_wavenumbers(nx, ny))
            values = scipy.fft.irfft2(spectrum, s=(nx, ny), workers=self.workers)
            support.replace_from_box(self.level, values, i0, j0)
        self.last_substeps = 1
        return 1
