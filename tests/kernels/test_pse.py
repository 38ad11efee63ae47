"""PSE kernels (seed Eq. 11): continuous moments, the lattice stencil, its symbol.

A PSE kernel eta of order r approximates the Laplacian when int z_1^2 eta = 2 and every
other moment of order < r + 2 vanishes. ``lattice_stencil`` refits the coefficients so
that the *discrete* second moment (and, for order 4, the discrete x_1^4 moment) holds
exactly; these tests check both, the action of the stencil on polynomials, and that
``max_rate`` bounds the decay rate of every Fourier mode.
"""

import numpy as np
import pytest

from taichi_mr.kernels.pse import PSE_KERNELS, lattice_stencil

KERNELS = sorted(PSE_KERNELS)
EPS = np.finfo(float).eps
NU = 0.013
H = 0.1


def _quadrature(kernel, f):
    """int f(z) eta(z) dz over the plane (midpoint rule, spectrally accurate here)."""
    step = 0.1
    z = np.arange(-10.0, 10.0, step) + step / 2
    z1, z2 = np.meshgrid(z, z, indexing="ij")
    return float((f(z1, z2) * kernel.eta(z1**2 + z2**2)).sum() * step**2)


@pytest.mark.parametrize("name", KERNELS)
def test_continuous_moments(name):
    kernel = PSE_KERNELS[name]
    m = lambda f: _quadrature(kernel, f)  # noqa: E731
    assert m(lambda a, b: a**2) == pytest.approx(2.0, rel=1e-12)
    assert m(lambda a, b: b**2) == pytest.approx(2.0, rel=1e-12)
    # odd and mixed second moments vanish by symmetry
    for f in (lambda a, b: a, lambda a, b: b, lambda a, b: a * b, lambda a, b: a**3,
              lambda a, b: a**2 * b):
        assert abs(m(f)) < 1e-13
    fourth = [m(lambda a, b: a**4), m(lambda a, b: a**2 * b**2), m(lambda a, b: b**4)]
    if kernel.order >= 4:
        assert np.abs(fourth).max() < 1e-13
        # the order-4 kernel is not of order 6: a sixth moment survives
        assert abs(m(lambda a, b: a**6)) > 1.0
    else:
        # the second-order Gaussian keeps its fourth moments (3, 1, 3): the order is tight
        assert fourth == pytest.approx([3.0, 1.0, 3.0], rel=1e-12)


def test_known_kernels():
    assert PSE_KERNELS["gaussian2"].order == 2
    assert PSE_KERNELS["gaussian4"].order == 4


def _fit_condition(kernel, core_ratio, cutoff=5.0):
    """Condition number of the moment system lattice_stencil solves (independently)."""
    radius = int(np.ceil(cutoff * core_ratio))
    r = np.arange(-radius, radius + 1)
    di, dj = np.meshgrid(r, r, indexing="ij")
    keep = ((di**2 + dj**2) <= (cutoff * core_ratio) ** 2) & ((di != 0) | (dj != 0))
    x1 = di[keep] / core_ratio
    z2 = (di[keep] ** 2 + dj[keep] ** 2) / core_ratio**2
    basis = [z2**k * np.exp(-z2) for k in range(len(kernel.coefficients))]
    rows = [x1**2, x1**4][:len(basis)]
    return np.linalg.cond(np.array([[(c * b).sum() for b in basis] for c in rows]))


def _discrete(stencil, f):
    d = stencil.offsets * H
    return float((stencil.weights * f(d[:, 0], d[:, 1])).sum())


@pytest.mark.parametrize("name", KERNELS)
@pytest.mark.parametrize("core_ratio", [0.5, 1.0, 2.0])
def test_stencil_discrete_moments(name, core_ratio):
    """sum_q W_q d_1^2 = 2 nu exactly (and sum W d_1^4 = 0 for order 4)."""
    kernel = PSE_KERNELS[name]
    stencil = lattice_stencil(kernel, NU, H, core_ratio)
    # the refit is exact up to the conditioning of its small linear system
    # (about 20 for core_ratio >= 1, about 1e5 for gaussian4 at core_ratio 0.5)
    tolerance = 8 * EPS * max(_fit_condition(kernel, core_ratio), 4.0)
    scale = 2 * NU
    assert abs(_discrete(stencil, lambda a, b: a**2) - scale) <= tolerance * scale
    assert abs(_discrete(stencil, lambda a, b: b**2) - scale) <= tolerance * scale
    # symmetric offsets and weights: the odd and mixed moments vanish
    for f in (lambda a, b: a, lambda a, b: b, lambda a, b: a * b, lambda a, b: a**3,
              lambda a, b: a * b**2):
        magnitude = float(np.abs(stencil.weights * f(*(stencil.offsets * H).T)).sum())
        assert abs(_discrete(stencil, f)) <= 8 * EPS * magnitude
    # the stencil is symmetric: offset q and -q carry the same weight
    index = {tuple(o): w for o, w in zip(stencil.offsets, stencil.weights)}
    assert all(index[(-a, -b)] == w and index[(b, a)] == pytest.approx(w, rel=1e-14)
               for (a, b), w in index.items())
    fourth = _discrete(stencil, lambda a, b: a**4)
    eps2 = (core_ratio * H) ** 2
    if kernel.order >= 4:
        assert abs(fourth) <= tolerance * scale * eps2
        assert abs(_discrete(stencil, lambda a, b: b**4)) <= tolerance * scale * eps2
    elif core_ratio >= 1:
        # the continuous value 3 (in units of nu eps^2), up to the aliasing error of the
        # lattice quadrature, about (pi r)^4 exp(-pi^2 r^2) for r = core_ratio (1% at
        # r = 1), and the truncation at 5 eps, about 5^4 exp(-25) (1e-8)
        aliasing = {1.0: 2e-2, 2.0: 1e-7}[core_ratio]
        assert fourth == pytest.approx(3 * NU * eps2, rel=aliasing)


def _apply(stencil, f, x, y):
    """(L f)(x, y) = sum_q W_q (f(x + d_q) - f(x)) at points (x, y), and a round-off bound."""
    d = stencil.offsets * H
    fx = f(x, y)
    shifted = f(x[:, None] + d[None, :, 0], y[:, None] + d[None, :, 1])
    value = (stencil.weights * (shifted - fx[:, None])).sum(axis=1)
    bound = 8 * EPS * (np.abs(stencil.weights) * (np.abs(shifted) + np.abs(fx)[:, None])).sum(axis=1)
    return value, bound


def _monomial(a, b):
    f = lambda x, y: x**a * y**b  # noqa: E731
    lap = lambda x, y: (a * (a - 1) * x ** max(a - 2, 0) * y**b  # noqa: E731
                        + b * (b - 1) * x**a * y ** max(b - 2, 0))
    return f, lap


def _points():
    rng = np.random.default_rng(3)
    i, j = rng.integers(-15, 16, size=(2, 40))
    return i * H, j * H


def _exact_monomials(kernel):
    """Monomials x^a y^b on which the stencil of this kernel is exactly nu * Laplacian."""
    if kernel.order >= 4:
        # x^a y^b up to degree 5, except those needing the mixed moment sum W a^2 b^2
        return [(a, b) for a in range(6) for b in range(6 - a) if a < 2 or b < 2]
    return [(a, b) for a in range(4) for b in range(4 - a)]


@pytest.mark.parametrize("name", KERNELS)
@pytest.mark.parametrize("core_ratio", [1.0, 2.0])
def test_stencil_is_exact_on_polynomials(name, core_ratio):
    kernel = PSE_KERNELS[name]
    stencil = lattice_stencil(kernel, NU, H, core_ratio)
    x, y = _points()
    for a, b in _exact_monomials(kernel):
        f, lap = _monomial(a, b)
        value, bound = _apply(stencil, f, x, y)
        error = np.abs(value - NU * lap(x, y))
        assert np.all(error <= bound), f"{name}: x^{a} y^{b} off by {error.max():.2e}"


@pytest.mark.parametrize("name", KERNELS)
def test_stencil_is_not_exact_beyond_its_order(name):
    """One degree up, the stencil leaves a truncation error (the order is tight)."""
    kernel = PSE_KERNELS[name]
    stencil = lattice_stencil(kernel, NU, H, 1.0)
    x, y = _points()
    f, lap = _monomial(kernel.order + 2, 0)
    value, bound = _apply(stencil, f, x, y)
    assert np.abs(value - NU * lap(x, y)).max() > 1e3 * bound.max()


@pytest.mark.parametrize("core_ratio", [1.0, 2.0])
def test_gaussian4_mixed_quartic_error_is_the_mixed_moment(core_ratio):
    """On x^2 y^2 the order-4 stencil misses by exactly M = sum_q W_q d_1^2 d_2^2.

    The refit enforces the x_1^4 moment only, so M is the lattice's aliasing error of
    the continuous zero: it makes the stencil second order (with a small constant) on
    functions with d_xxyy f != 0. It decays like exp(-pi^2 core_ratio^2).
    """
    stencil = lattice_stencil(PSE_KERNELS["gaussian4"], NU, H, core_ratio)
    x, y = _points()
    f, lap = _monomial(2, 2)
    value, bound = _apply(stencil, f, x, y)
    mixed = _discrete(stencil, lambda a, b: a**2 * b**2)
    assert np.all(np.abs(value - NU * lap(x, y) - mixed) <= bound)
    relative = abs(mixed) / (2 * NU * (core_ratio * H) ** 2)
    assert relative < {1.0: 0.1, 2.0: 1e-6}[core_ratio]


def test_gaussian4_stencil_is_exact_on_all_quartics():
    stencil = lattice_stencil(PSE_KERNELS["gaussian4"], NU, H, 1.0)
    x, y = _points()
    f, lap = _monomial(2, 2)
    value, bound = _apply(stencil, f, x, y)
    assert np.all(np.abs(value - NU * lap(x, y)) <= bound)


def _symbol(stencil, kx, ky):
    phase = kx[..., None] * stencil.offsets[:, 0] + ky[..., None] * stencil.offsets[:, 1]
    # cos(phase) - 1 written as -2 sin^2(phase / 2): accurate at small phases
    return (stencil.weights * (-2.0 * np.sin(phase / 2) ** 2)).sum(axis=-1)


@pytest.mark.parametrize("name", KERNELS)
@pytest.mark.parametrize("core_ratio", [0.5, 1.0, 2.0])
def test_max_rate_bounds_the_symbol(name, core_ratio):
    stencil = lattice_stencil(PSE_KERNELS[name], NU, H, core_ratio)
    rate = stencil.max_rate()
    assert rate > 0
    rng = np.random.default_rng(11)
    k = rng.uniform(-np.pi, np.pi, size=(2, 20000))
    grid = np.linspace(-np.pi, np.pi, 241)
    gx, gy = np.meshgrid(grid, grid, indexing="ij")
    symbol = np.concatenate([_symbol(stencil, k[0], k[1]), _symbol(stencil, gx, gy).ravel()])
    # no mode grows (the operator is dissipative), and none decays faster than max_rate
    assert symbol.max() <= 1e-12 * rate
    assert -symbol.min() <= rate * (1 + 1e-12)
    # the bound is attained, not just safe (it drives the sub-step count)
    assert -symbol.min() >= rate * (1 - 1e-12)
    # small wavenumbers: the symbol is -nu |k|^2 (k per unit length)
    small = np.array([1e-4, 0.7e-4])
    assert _symbol(stencil, small[:1], small[1:])[0] == pytest.approx(
        -NU * (small**2).sum() / H**2, rel=1e-5)


@pytest.mark.parametrize("name", KERNELS)
@pytest.mark.parametrize("core_ratio", [0.5, 1.0, 2.0])
def test_separable_factors_give_the_weights(name, core_ratio):
    """sum_ij coupling_ij filters_i(d1) filters_j(d2) is the weight of every offset,
    to round-off, and the square it spans is the stencil's (its centre aside)."""
    stencil = lattice_stencil(PSE_KERNELS[name], NU, H, core_ratio)
    r = stencil.radius
    square = np.einsum("ij,ia,jb->ab", stencil.coupling, stencil.filters, stencil.filters)
    assert square.shape == (2 * r + 1,) * 2
    assert len(stencil.offsets) == (2 * r + 1) ** 2 - 1
    at = (stencil.offsets[:, 0] + r, stencil.offsets[:, 1] + r)
    # the round-off of the sums, whose coupling is large where the fit is ill conditioned
    # (gaussian4 at core_ratio 0.5: entries near 1e5 that cancel)
    magnitude = np.einsum("ij,ia,jb->ab", np.abs(stencil.coupling), np.abs(stencil.filters),
                          np.abs(stencil.filters))[at]
    bound = 16 * EPS * (magnitude + np.abs(stencil.weights))
    assert np.all(np.abs(square[at] - stencil.weights) <= bound)
