"""Remeshing (interpolation) kernels: M'4, Lambda_{2,2} and M'6.

Each kernel is a 1D weight W(x) (x in units of the lattice spacing) used as a tensor
product in 2D. It is registered with its half-support (W = 0 for |x| >= support), the
highest moment it conserves and a citation, together with a Taichi function and a
NumPy twin of the same formula. All three are interpolating (W(0) = 1, W(k) = 0 for
nonzero integers k), so remeshing particles that sit on nodes is the identity.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
import taichi as ti

from .registry import Registry


@dataclass(frozen=True)
class RemeshKernel:
    """A registered remeshing kernel."""

    name: str
    support: int          # W(x) = 0 for |x| >= support
    moments: int          # moments 0..moments are conserved
    reference: str
    weight: Callable      # Taichi function W(x)
    weight_numpy: Callable

    @property
    def order(self) -> int:
        """Order of accuracy of interpolation with this kernel."""
        return self.moments + 1

    @property
    def width(self) -> int:
        """Number of nodes per axis a particle touches."""
        return 2 * self.support


REMESH_KERNELS = Registry("remeshing kernel")


def _mp4_numpy(x):
    a = np.abs(x)
    return np.where(a < 1, 1 - 2.5 * a**2 + 1.5 * a**3,
                    np.where(a < 2, 0.5 * (2 - a) ** 2 * (1 - a), 0.0))


@ti.func
def _mp4(x):
    a = ti.abs(x)
    w = 0.0 * a
    if a < 1:
        w = 1 - 2.5 * a * a + 1.5 * a * a * a
    elif a < 2:
        w = 0.5 * (2 - a) * (2 - a) * (1 - a)
    return w


def _lambda22_numpy(x):
    a = np.abs(x)
    inner = 1 - a**2 - 4.5 * a**3 + 7.5 * a**4 - 3 * a**5
    outer = 0.5 * (a - 2) ** 3 * (a - 1) * (2 * a - 1)
    return np.where(a < 1, inner, np.where(a < 2, outer, 0.0))


@ti.func
def _lambda22(x):
    a = ti.abs(x)
    w = 0.0 * a
    if a < 1:
        w = 1 - a * a - 4.5 * a**3 + 7.5 * a**4 - 3 * a**5
    elif a < 2:
        w = 0.5 * (a - 2) ** 3 * (a - 1) * (2 * a - 1)
    return w


def _mp6_numpy(x):
    a = np.abs(x)
    w0 = 1 - 1.25 * a**2 - 35 / 12 * a**3 + 5.25 * a**4 - 25 / 12 * a**5
    w1 = (a - 1) * (a - 2) * (25 * a**3 - 114 * a**2 + 153 * a - 48) / 24
    w2 = -((a - 3) ** 3) * (a - 2) * (5 * a - 8) / 24
    return np.where(a < 1, w0, np.where(a < 2, w1, np.where(a < 3, w2, 0.0)))


@ti.func
def _mp6(x):
    a = ti.abs(x)
    w = 0.0 * a
    if a < 1:
        w = 1 - 1.25 * a * a - 35.0 / 12.0 * a**3 + 5.25 * a**4 - 25.0 / 12.0 * a**5
    elif a < 2:
        w = (a - 1) * (a - 2) * (25 * a**3 - 114 * a * a + 153 * a - 48) / 24.0
    elif a < 3:
        w = -((a - 3) ** 3) * (a - 2) * (5 * a - 8) / 24.0
    return w


REMESH_KERNELS.register(RemeshKernel(
    "mp4", 2, 2, "Monaghan 1985, M'4 (Lambda_{2,1}); seed Eq. 27", _mp4, _mp4_numpy))
REMESH_KERNELS.register(RemeshKernel(
    "lambda22", 2, 2, "Bergdorf & Koumoutsakos 2006, Lambda_{2,2} (C2)", _lambda22,
    _lambda22_numpy))
REMESH_KERNELS.register(RemeshKernel(
    "mp6", 3, 4, "Bergdorf & Koumoutsakos 2006, M'6 (Lambda_{4,2})", _mp6, _mp6_numpy))


def get_remesh_kernel(name: str) -> RemeshKernel:
    """The remeshing kernel called ``name`` (SceneError if unknown)."""
    return REMESH_KERNELS.get_named(name)
