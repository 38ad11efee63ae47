"""Isotropic PSE diffusion on a level: the separable stencil against a direct sum.

The level's PSE applies its lattice stencil as 1D filters along each axis
(:class:`taichi_mr.kernels.pse.LatticeStencil`). One diffusion step of one sub-step
must equal, node for node, Heun's step of the operator written directly from the
stencil's offsets and weights in NumPy,

    L(w)_p = m_p sum_q W_q m_{p+q} (w_{p+q} - w_p),

on a support of scattered blocks (dilated by one block, as the step does; holes and
the index range's corner, where the mask and the bounds matter) and on a periodic
level (indices wrapping).
"""

import numpy as np
import pytest
from scipy import ndimage

from taichi_mr.lattice import support
from taichi_mr.lattice.level import Level
from taichi_mr.operators.diffusion import IsotropicPSE
from taichi_mr.stepping.runge_kutta import get_runge_kutta

NU = 0.01
H = 0.05
BLOCK = 8
N = 96


def _shifted(values, di, dj, periodic):
    """values[p + (di, dj)] at every node p: wrapped, or 0 beyond the array."""
    if periodic:
        return np.roll(values, (-di, -dj), axis=(0, 1))
    out = np.zeros_like(values)
    n, m = values.shape
    out[max(-di, 0):n - max(di, 0), max(-dj, 0):m - max(dj, 0)] = \
        values[max(di, 0):n - max(-di, 0), max(dj, 0):m - max(-dj, 0)]
    return out


def _direct_rate(stencil, w, mask, periodic):
    total = np.zeros_like(w)
    for (di, dj), weight in zip(stencil.offsets, stencil.weights):
        m = _shifted(mask, di, dj, periodic)
        total += weight * m * (_shifted(w, di, dj, periodic) - w)
    return total * mask


def _heun(stencil, w, mask, dt, periodic):
    k0 = _direct_rate(stencil, w, mask, periodic)
    k1 = _direct_rate(stencil, w + dt * k0, mask, periodic)
    return w + 0.5 * dt * (k0 + k1)


def _vorticity(periodic, rng):
    """A smooth field times random values on a few blocks (all of them when periodic)."""
    blocks = np.zeros((N // BLOCK,) * 2, dtype=bool)
    if periodic:
        blocks[:] = True
    else:
        blocks[0, 0] = blocks[5:8, 4:6] = blocks[9, 2] = True     # a corner, a patch, a hole
    cells = np.kron(blocks, np.ones((BLOCK, BLOCK), dtype=bool))
    return np.where(cells, 1 + rng.random((N, N)), 0.0), blocks


@pytest.mark.parametrize("periodic", [False, True])
@pytest.mark.parametrize("kernel, core_ratio", [("gaussian2", 1.0), ("gaussian4", 1.0),
                                                ("gaussian2", 0.5), ("gaussian2", 1.5)])
def test_a_diffusion_step_is_the_direct_sum_over_the_stencil(kernel, core_ratio, periodic):
    rng = np.random.default_rng(5)
    omega, blocks = _vorticity(periodic, rng)
    level = Level(H, (0.0, 0.0), (N, N), periodic=periodic, block=BLOCK)
    try:
        support.write_dense(level, omega, 0, 0)
        pse = IsotropicPSE(level, NU, kernel, core_ratio, get_runge_kutta("rk2"))
        dt = 0.5 / pse.max_rate               # within the stability bound: one sub-step
        assert pse.substeps(dt) == 1
        assert pse.step(dt) == 1
        stepped = support.read_dense(level, 0, 0, N, N)
    finally:
        level.close()
    if not periodic:
        blocks = ndimage.binary_dilation(blocks, structure=np.ones((3, 3), dtype=bool))
    mask = np.kron(blocks, np.ones((BLOCK, BLOCK))).astype(float)
    expected = _heun(pse.stencil, omega, mask, dt, periodic)
    scale = np.abs(omega).max()
    assert np.abs(stepped - expected).max() <= 1e-13 * scale
    assert np.all(stepped[mask == 0] == 0)
    # and the step moved something: the test would see a PSE that did nothing
    assert np.abs(stepped - omega).max() > 1e-3 * scale
