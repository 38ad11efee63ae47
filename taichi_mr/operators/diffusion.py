"""Isotropic PSE diffusion on a level (seed Eq. 11), with explicit sub-steps.

d omega_p / dt = sum_q W_q m_{p+q} (omega_{p+q} - omega_p), with the stencil W of
:func:`taichi_mr.kernels.pse.lattice_stencil` (already scaled by nu / eps^2) and m the
activity mask: only pairs of active nodes exchange, so every exchange is symmetric
and a diffusion step conserves circulation to round-off. Before diffusing, the
support is dilated by one block so that vorticity can spread. Each step is split into
as many sub-steps of the chosen Runge-Kutta scheme as its real stability interval
requires.
"""


import numpy as np
import taichi as ti

from ..lattice.level import deactivate_blocks

from ..kernels.pse import get_pse_kernel, lattice_stencil
from ..lattice import support
from ..stepping.runge_kutta import RungeKutta
from ..stepping.timestep import diffusion_substeps


@ti.kernel
def _pse_rate(omega: ti.template(), source: ti.template(), mask: ti.template(),
              rate: ti.template(), offsets: ti.types.ndarray(), weights: ti.types.ndarray(),
              nx: ti.i32, ny: ti.i32, periodic: ti.template()):
    for i, j in omega:
        total = 0.0
        connected = 0.0
        for q in range(weights.shape[0]):
            ii = i + offsets[q, 0]
            jj = j + offsets[q, 1]
            inside = True
            if ti.static(periodic):
                ii = ii % nx
                jj = jj % ny
            else:
                # nodes beyond the index range hold nothing (and must not be read)
                inside = 0 <= ii < nx and 0 <= jj < ny
            if inside:
                total += weights[q] * source[ii, jj]
                connected += weights[q] * ti.cast(mask[ii, jj], ti.f64)
        rate[i, j] = total - connected * source[i, j]


@ti.kernel
def _combine(omega: ti.template(), target: ti.template(), r0: ti.template(),
             r1: ti.template(), r2: ti.template(), r3: ti.template(),
             c: ti.types.vector(4, ti.f64)):
    for i, j in omega:
        target[i, j] = (omega[i, j] + c[0] * r0[i, j] + c[1] * r1[i, j] + c[2] * r2[i, j]
                        + c[3] * r3[i, j])


class IsotropicPSE:
    """Explicit PSE diffusion of a level's vorticity with viscosity ``viscosity``."""

    def __init__(self, level, viscosity: float, kernel: str, core_ratio: float,
                 stepper: RungeKutta, safety: float = 0.9):
        self.level = level
        self.kernel = get_pse_kernel(kernel)
        self.stepper = stepper
        self.stencil = lattice_stencil(self.kernel, viscosity, level.h, core_ratio)
        self.offsets = np.ascontiguousarray(self.stencil.offsets)
        self.weights = np.ascontiguousarray(self.stencil.weights)
        self.max_rate = self.stencil.max_rate()
        self.bound = stepper.stability_bound()
        self.safety = safety
        self.last_substeps = 0

    def substeps(self, dt: float) -> int:
        """Sub-steps needed for a diffusion step of length dt."""
        return diffusion_substeps(dt, self.max_rate, self.bound, self.safety)

    def step(self, dt: float) -> int:
        """Diffuse the level's vorticity over dt; returns the number of sub-steps."""
        level = self.level
        s = level.storage
        if not level.periodic:
            support.dilate_support(level)
        support.mark_active_nodes(level)
        n = self.substeps(dt)
        h = dt / n
        rates = s.stage_rate
        a, b = self.stepper.a, self.stepper.b
        for _ in range(n):
            for k in range(self.stepper.stages):
                coefficients = np.zeros(4)
                coefficients[:k] = h * a[k, :k]
                if k == 0:
                    source = s.omega
                else:
                    _combine(s.omega, s.scratch, *rates, coefficients)
                    source = s.scratch
                _pse_rate(s.omega, source, s.mask, rates[k], self.offsets, self.weights,
                          level.shape[0], level.shape[1], level.periodic)
            coefficients = np.zeros(4)
            coefficients[:self.stepper.stages] = h * b
            _combine(s.omega, s.omega, *rates, coefficients)
        deactivate_blocks(s.scratch_pointer)
        self.last_substeps = n
        return n
