"""Remeshing (interpolation) kernels: M'4, Lambda_{2,2}, M'6 and Lambda_{6,4}.

Each kernel is a 1D weight W(x) (x in units of the lattice spacing) used as a tensor
product in 2D. It is registered with its half-support (W = 0 for |x| >= support), the
highest moment it conserves and a citation, together with its polynomial pieces
(Taichi functions of a = |x| on [k, k + 1), k = 0 .. support - 1) and a NumPy twin of
the same formula. All four are interpolating (W(0) = 1, W(k) = 0 for nonzero integers
k), so remeshing particles that sit on nodes is the identity.

From the pieces the kernel builds two Taichi functions: ``weight(x)``, W at any x
(which piece applies is decided at run time), and ``stencil_weights(f)``, the 2 support
weights W(f + support - 1 - c), c = 0 .. 2 support - 1, of the nodes a particle at
fraction f in [0, 1) past a node reaches: there each node's piece is known in advance,
so the stencils of the transfers evaluate polynomials without branches (about 1.7x
faster than 2 support calls of ``weight`` in a P2M).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from fractions import Fraction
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
    pieces: tuple         # Taichi functions of a = |x|, W on [k, k + 1)
    weight_numpy: Callable
    weight: Callable = field(init=False)            # Taichi function W(x)
    stencil_weights: Callable = field(init=False)   # Taichi function of f in [0, 1)

    def __post_init__(self):
        if len(self.pieces) != self.support:
            raise ValueError(f"kernel {self.name!r} needs one piece per unit of support")
        object.__setattr__(self, "weight", _piecewise(self.pieces))
        object.__setattr__(self, "stencil_weights", _stencil_weights(self.pieces))

    @property
    def order(self) -> int:
        """Order of accuracy of interpolation with this kernel."""
        return self.moments + 1

    @property
    def width(self) -> int:
        """Number of nodes per axis a particle touches."""
        return 2 * self.support


def _piecewise(pieces) -> Callable:
    """The Taichi function W(x) of a kernel given by its pieces."""

    @ti.func
    def weight(x):
        a = ti.abs(x)
        w = 0.0 * a
        for k in ti.static(range(len(pieces))):
            if k <= a < k + 1:
                w = ti.static(pieces[k])(a)
        return w

    return weight


def _stencil_weights(pieces) -> Callable:
    """The Taichi function of the weights W(f + s - 1 - c), c = 0 .. 2 s - 1, for a
    fraction f in [0, 1) (s = len(pieces)): node c's piece is s - 1 - c at a = f + s -
    1 - c left of the particle and c - s at a = c - s + 1 - f right of it."""
    s = len(pieces)

    @ti.func
    def stencil_weights(f):
        w = ti.Vector([0.0 * f] * (2 * s))
        for c in ti.static(range(2 * s)):
            if ti.static(c < s):
                w[c] = ti.static(pieces[s - 1 - c])(f + (s - 1 - c))
            else:
                w[c] = ti.static(pieces[c - s])((c - s + 1) - f)
        return w

    return stencil_weights


REMESH_KERNELS = Registry("remeshing kernel")


def _mp4_numpy(x):
    a = np.abs(x)
    return np.where(a < 1, 1 - 2.5 * a**2 + 1.5 * a**3,
                    np.where(a < 2, 0.5 * (2 - a) ** 2 * (1 - a), 0.0))


@ti.func
def _mp4_inner(a):
    return 1 - 2.5 * a * a + 1.5 * a * a * a


@ti.func
def _mp4_outer(a):
    return 0.5 * (2 - a) * (2 - a) * (1 - a)


def _lambda22_numpy(x):
    a = np.abs(x)
    inner = 1 - a**2 - 4.5 * a**3 + 7.5 * a**4 - 3 * a**5
    outer = 0.5 * (a - 2) ** 3 * (a - 1) * (2 * a - 1)
    return np.where(a < 1, inner, np.where(a < 2, outer, 0.0))


@ti.func
def _lambda22_inner(a):
    return 1 - a * a - 4.5 * a**3 + 7.5 * a**4 - 3 * a**5


@ti.func
def _lambda22_outer(a):
    return 0.5 * (a - 2) ** 3 * (a - 1) * (2 * a - 1)


def _mp6_numpy(x):
    a = np.abs(x)
    w0 = (1 - a) * (25 * a**4 - 38 * a**3 - 3 * a**2 + 12 * a + 12) / 12
    w1 = (a - 1) * (a - 2) * (25 * a**3 - 114 * a**2 + 153 * a - 48) / 24
    w2 = -((a - 3) ** 3) * (a - 2) * (5 * a - 8) / 24
    return np.where(a < 1, w0, np.where(a < 2, w1, np.where(a < 3, w2, 0.0)))


@ti.func
def _mp6_inner(a):
    return (1 - a) * (25 * a**4 - 38 * a**3 - 3 * a * a + 12 * a + 12) / 12.0


@ti.func
def _mp6_middle(a):
    return (a - 1) * (a - 2) * (25 * a**3 - 114 * a * a + 153 * a - 48) / 24.0


@ti.func
def _mp6_outer(a):
    return -((a - 3) ** 3) * (a - 2) * (5 * a - 8) / 24.0


REMESH_KERNELS.register(RemeshKernel(
    "mp4", 2, 2, "Monaghan 1985, M'4 (Lambda_{2,1}); seed Eq. 27", (_mp4_inner, _mp4_outer),
    _mp4_numpy))
REMESH_KERNELS.register(RemeshKernel(
    "lambda22", 2, 2, "Bergdorf & Koumoutsakos 2006, Lambda_{2,2} (C2)",
    (_lambda22_inner, _lambda22_outer), _lambda22_numpy))
REMESH_KERNELS.register(RemeshKernel(
    "mp6", 3, 4, "Bergdorf & Koumoutsakos 2006, M'6 (Lambda_{4,2})",
    (_mp6_inner, _mp6_middle, _mp6_outer), _mp6_numpy))


# Lambda_{6,4} (Cottet, Etancelin, Perignon & Picard 2014): the even, interpolating
# piecewise polynomial of degree 9 on [-4, 4], C4, conserving moments 0 .. 6 (unique with
# these properties; the same conditions give M'4, Lambda_{2,2} and M'6 above). Its
# zeros are factored out, so that it is exact at the nodes: piece 0 is
# (1 - a) (1 + a + a^2 Q_0), piece k >= 1 is (a - k) (a - k - 1) Q_k, each Q_k given by
# its coefficients of t^0, t^1, ... in t = a - k - 1/2. Centred, the sums of |c_i t^i|
# stay below 5, where the monomials of a reach 4e6 on the third piece.
_LAMBDA64 = tuple(tuple(float(Fraction(c)) for c in piece.split()) for piece in (
    "-311/256 -479/256 4147/1152 1639/288 -91/8 -1015/144 1015/72",
    "245/512 -8741/7680 -37/320 7409/1920 1/160 -4291/480 0 203/24",
    "-49/512 797/2560 29/576 -2459/1920 -1/288 4291/1440 0 -203/72",
    "5/512 -107/2560 -17/2880 349/1920 1/1440 -613/1440 0 29/72"))


def _factored_piece(k: int, coefficients: tuple) -> Callable:
    """The Taichi function of piece k of a kernel stored as :data:`_LAMBDA64` is: its
    factor Q_k by Horner, times the piece's zeros."""

    @ti.func
    def piece(a):
        t = a - (k + 0.5)
        q = 0.0 * a + coefficients[-1]
        for i in ti.static(range(len(coefficients) - 2, -1, -1)):
            q = q * t + coefficients[i]
        value = 0.0 * a
        if ti.static(k == 0):
            value = (1 - a) * (1 + a + a * a * q)
        else:
            value = (a - k) * (a - (k + 1)) * q
        return value

    return piece


def _factored_numpy(pieces: tuple) -> Callable:
    """The NumPy twin of a kernel whose pieces are :func:`_factored_piece`'s."""

    def weight(x):
        a = np.abs(x)
        values = []
        for k, c in enumerate(pieces):
            q = np.polynomial.polynomial.polyval(a - (k + 0.5), c)
            values.append((1 - a) * (1 + a + a * a * q) if k == 0 else (a - k) * (a - (k + 1)) * q)
        k = np.minimum(np.floor(a), len(pieces) - 1).astype(int)
        return np.where(a < len(pieces), np.choose(k, values), 0.0)

    return weight


REMESH_KERNELS.register(RemeshKernel(
    "lambda64", 4, 6, "Cottet, Etancelin, Perignon & Picard 2014, Lambda_{6,4} (C4)",
    tuple(_factored_piece(k, c) for k, c in enumerate(_LAMBDA64)), _factored_numpy(_LAMBDA64)))


def get_remesh_kernel(name: str) -> RemeshKernel:
    """The remeshing kernel called ``name`` (SceneError if unknown)."""
    return REMESH_KERNELS.get_named(name)
