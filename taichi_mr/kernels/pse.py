"""Particle strength exchange (PSE) kernels for the Laplacian (seed Eq. 11).

A PSE kernel eta(z) = p(|z|^2) exp(-|z|^2) approximates the Laplacian through

    Delta w(x_p) ~ (1/eps^2) sum_q v_q (w_q - w_p) eta_eps(x_p - x_q),
    eta_eps(x) = eps^-2 eta(x / eps),

provided int z_i^2 eta = 2 and, for order r, the other moments of order < r + 2
vanish. On a lattice the quadrature of those moments is itself exponentially
accurate in eps/h; :func:`lattice_stencil` removes even that error by fitting the
polynomial coefficients so that the *discrete* moments hold exactly.

The lattice stencil covers the square of offsets within ``radius`` = ceil(cutoff eps
/ h) along each axis (the weights beyond cutoff eps, in its corners, are below
exp(-cutoff^2) of the largest). On that square every kernel is a short sum of
products of 1D factors: |z|^(2k) exp(-|z|^2) = sum_i C(k, i) z_1^(2i) z_2^(2(k-i))
exp(-z_1^2) exp(-z_2^2), so the stencil is applied as 1D filters along each axis
(:attr:`LatticeStencil.filters` and :attr:`LatticeStencil.coupling`), 2 (2 radius +
1) terms a node for the second-order Gaussian instead of (2 radius + 1)^2.
"""

from __future__ import annotations

from dataclasses import dataclass
from math import comb

import numpy as np

from .registry import Registry


@dataclass(frozen=True)
class PSEKernel:
    """A registered PSE kernel eta(z) = (sum_k c_k |z|^(2k)) exp(-|z|^2)."""

    name: str
    order: int
    coefficients: tuple   # continuous-moment coefficients c_k
    reference: str

    def eta(self, z2):
        """The kernel as a function of |z|^2 (NumPy)."""
        z2 = np.asarray(z2, dtype=float)
        poly = sum(c * z2**k for k, c in enumerate(self.coefficients))
        return poly * np.exp(-z2)


PSE_KERNELS = Registry("PSE kernel")
PSE_KERNELS.register(PSEKernel(
    "gaussian2", 2, (4 / np.pi,), "Degond & Mas-Gallic 1989; seed Eq. 11"))
PSE_KERNELS.register(PSEKernel(
    "gaussian4", 4, (12 / np.pi, -4 / np.pi), "Cottet & Koumoutsakos 2000, Sec. 5.2"))


def get_pse_kernel(name: str) -> PSEKernel:
    """The PSE kernel called ``name`` (SceneError if unknown)."""
    return PSE_KERNELS.get_named(name)


@dataclass(frozen=True)
class LatticeStencil:
    """Offsets (in nodes) and weights of a PSE operator on a uniform lattice.

    ``apply`` semantics: (L w)_p = sum_q weights_q (w_{p+q} - w_p), with weights
    already scaled by nu / eps^2, so L approximates nu * Laplacian. The weights
    factor as weights(d) = sum_ij coupling[i, j] filters[i, d_1 + radius]
    filters[j, d_2 + radius] (the node itself, d = 0, included in the sum: its
    exchange with itself is zero).
    """

    offsets: np.ndarray   # (m, 2) int
    weights: np.ndarray   # (m,) float
    radius: int
    filters: np.ndarray   # (n, 2 radius + 1) float: 1D factors along an axis
    coupling: np.ndarray  # (n, n) float

    def max_rate(self) -> float:
        """The largest decay rate -min_k sum_q W_q (cos(k.d_q) - 1) of the operator."""
        k = np.linspace(0.0, np.pi, 129)
        kx, ky = np.meshgrid(k, k, indexing="ij")
        phase = kx[..., None] * self.offsets[:, 0] + ky[..., None] * self.offsets[:, 1]
        symbol = (self.weights * (np.cos(phase) - 1.0)).sum(axis=-1)
        return float(-symbol.min())


def disc_offsets(radius: float) -> np.ndarray:
    """Lattice offsets (n, 2) of the nodes within ``radius`` of a node, itself excluded."""
    n = int(np.ceil(radius))
    r = np.arange(-n, n + 1)
    di, dj = np.meshgrid(r, r, indexing="ij")
    keep = ((di**2 + dj**2) <= radius**2) & ((di != 0) | (dj != 0))
    return np.stack([di[keep], dj[keep]], axis=1)


def square_offsets(radius: int) -> np.ndarray:
    """Lattice offsets (n, 2) of the nodes within ``radius`` of a node along each axis,
    itself excluded."""
    r = np.arange(-radius, radius + 1)
    di, dj = np.meshgrid(r, r, indexing="ij")
    keep = (di != 0) | (dj != 0)
    return np.stack([di[keep], dj[keep]], axis=1)


def lattice_stencil(kernel: PSEKernel, viscosity: float, h: float, core_ratio: float,
                    cutoff: float = 5.0) -> LatticeStencil:
    """The PSE stencil of ``kernel`` with eps = core_ratio * h on the square of
    half-width ceil(cutoff * eps / h) nodes.

    The polynomial coefficients are refitted so that the discrete second moment is
    exactly 2 eps^2 (and, for order 4, the discrete fourth moments sum W d1^4 and
    sum W d1^2 d2^2 exactly 0; that takes a third basis function |z|^4 exp(-|z|^2),
    since on a lattice the two fourth moments are independent).
    """
    radius = int(np.ceil(cutoff * core_ratio))
    offsets = square_offsets(radius)
    z2 = (offsets**2).sum(axis=1) / core_ratio**2
    x1 = offsets[:, 0] / core_ratio
    x2 = offsets[:, 1] / core_ratio
    quad = 1.0 / core_ratio**2                     # v_q / eps^2 in units of eps
    conditions = [x1**2]
    targets = [2.0]
    if kernel.order >= 4:                          # all fourth moments vanish
        conditions += [x1**4, x1**2 * x2**2]
        targets += [0.0, 0.0]
    basis = np.stack([z2**k * np.exp(-z2) for k in range(len(conditions))])
    matrix = np.array([[quad * (c * b).sum() for b in basis] for c in conditions])
    coefficients = np.linalg.solve(matrix, np.array(targets))
    eta = coefficients @ basis
    scale = viscosity / (core_ratio * h) ** 2 * quad
    # |z|^(2k) exp(-|z|^2) = sum_i C(k, i) [z1^(2i) exp(-z1^2)] [z2^(2(k - i)) exp(-z2^2)]
    z = np.arange(-radius, radius + 1) / core_ratio
    filters = np.stack([z ** (2 * i) * np.exp(-z**2) for i in range(len(coefficients))])
    coupling = np.zeros((len(coefficients),) * 2)
    for k, c in enumerate(coefficients):
        for i in range(k + 1):
            coupling[i, k - i] = scale * c * comb(k, i)
    return LatticeStencil(offsets.astype(np.int32), scale * eta, radius, filters, coupling)
