"""Remeshing kernels: discrete moments, interpolation, support, smoothness, Taichi = NumPy.

Every test loops over the registry, so a newly registered kernel is checked the day it
is added. The discrete moment conditions (seed Eq. 26-27) are

    sum_k W(x - k) (x - k)^m = delta_{m0}    for m = 0 .. kernel.moments

for every offset x; the next moment must fail, which shows the declared count is tight.
"""


import numpy as np
import pytest
import taichi as ti
from numpy.polynomial import polynomial as P

from taichi_mr.kernels.remeshing import REMESH_KERNELS

KERNELS = sorted(REMESH_KERNELS)

# Known smoothness of the registered kernels: W is C^r and W^(r+1) jumps somewhere.
# (M'4 is C1; Lambda_{2,2} and M'6 = Lambda_{4,2} are C2; Lambda_{6,4} is C4.)
REGULARITY = {"mp4": 1, "lambda22": 2, "mp6": 2, "lambda64": 4}


def _moments(kernel, x, m):
    """sum_k W(x - k) (x - k)^m for each offset in x (k over enough integers)."""
    k = np.arange(-kernel.support - 2, kernel.support + 3)
    d = x[:, None] - k[None, :]
    return (kernel.weight_numpy(d) * d**m).sum(axis=1)


@pytest.fixture(scope="module")
def offsets():
    rng = np.random.default_rng(20240601)
    # many random offsets, plus the nodes and midpoints (the special cases)
    return np.concatenate([rng.uniform(-1.0, 1.0, 2000), [0.0, 0.5, -0.5, 1e-9, 1 - 1e-9]])


@pytest.mark.parametrize("name", KERNELS)
def test_declared_moments_are_conserved(name, offsets):
    kernel = REMESH_KERNELS[name]
    for m in range(kernel.moments + 1):
        error = np.abs(_moments(kernel, offsets, m) - (1.0 if m == 0 else 0.0)).max()
        assert error < 1e-13, f"{name}: moment {m} off by {error:.2e}"


@pytest.mark.parametrize("name", KERNELS)
def test_next_moment_is_not_conserved(name, offsets):
    """The declared count is tight: moment (moments + 1) is violated at generic offsets."""
    kernel = REMESH_KERNELS[name]
    m = kernel.moments + 1
    error = np.abs(_moments(kernel, offsets, m)).max()
    assert error > 1e-2, f"{name}: moment {m} is conserved too ({error:.2e}); declare it"


def test_known_moment_counts():
    """The registry declares what the literature says (M'4, Lambda22: 0-2; M'6: 0-4;
    Lambda64: 0-6)."""
    assert REMESH_KERNELS["mp4"].moments == 2
    assert REMESH_KERNELS["lambda22"].moments == 2
    assert REMESH_KERNELS["mp6"].moments == 4
    assert REMESH_KERNELS["lambda64"].moments == 6
    assert (REMESH_KERNELS["mp4"].support, REMESH_KERNELS["lambda22"].support,
            REMESH_KERNELS["mp6"].support, REMESH_KERNELS["lambda64"].support) == (2, 2, 3, 4)


@pytest.mark.parametrize("name", KERNELS)
def test_interpolating(name):
    kernel = REMESH_KERNELS[name]
    k = np.arange(-kernel.support - 3, kernel.support + 4, dtype=float)
    w = kernel.weight_numpy(k)
    expected = (k == 0).astype(float)
    assert np.abs(w - expected).max() < 1e-15


@pytest.mark.parametrize("name", KERNELS)
def test_compact_support(name):
    kernel = REMESH_KERNELS[name]
    s = kernel.support
    outside = np.concatenate([np.linspace(s, s + 5, 101), -np.linspace(s, s + 5, 101)])
    assert np.all(kernel.weight_numpy(outside) == 0.0)
    # ... and the support is not larger than needed: W is nonzero just inside it
    assert abs(kernel.weight_numpy(np.array([s - 0.25]))[0]) > 1e-6


@pytest.mark.parametrize("name", KERNELS)
def test_even(name):
    kernel = REMESH_KERNELS[name]
    x = np.linspace(0, kernel.support + 1, 997)
    assert np.array_equal(kernel.weight_numpy(x), kernel.weight_numpy(-x))


def _one_sided_derivatives(kernel, b, side, count):
    """Derivatives 0..count-1 of W at b from the polynomial piece on one side.

    Each piece is a polynomial of degree <= 9, so a degree-9 fit on one side (over the
    whole piece) is exact to round-off.
    """
    t = np.linspace(0.0, 0.9, 31)
    fit = np.polynomial.Polynomial.fit(t, kernel.weight_numpy(b + side * t), 9)
    return np.array([fit.deriv(d)(0.0) * side**d for d in range(count)])


@pytest.mark.parametrize("name", KERNELS)
def test_continuity_at_breakpoints(name):
    """W is continuous at every breakpoint (0, 1, .., support) and as smooth as known."""
    kernel = REMESH_KERNELS[name]
    regularity = REGULARITY.get(name, 0)
    jumps = []
    for b in range(0, kernel.support + 1):
        left = _one_sided_derivatives(kernel, b, -1, regularity + 2)
        right = _one_sided_derivatives(kernel, b, +1, regularity + 2)
        jump = np.abs(right - left)
        for d in range(regularity + 1):
            assert jump[d] < 1e-9, f"{name}: derivative {d} jumps by {jump[d]:.2e} at {b}"
        jumps.append(jump[regularity + 1])
    if name in REGULARITY:
        assert max(jumps) > 0.5, f"{name} is smoother than C{regularity}"


_evaluators = {}


def _taichi_weights(kernel, x):
    """Evaluate the kernel's Taichi function at x through a one-line kernel."""
    if kernel.name not in _evaluators:
        weight = kernel.weight

        @ti.kernel
        def evaluate(x: ti.types.ndarray(), out: ti.types.ndarray()):
            for i in range(x.shape[0]):
                out[i] = weight(x[i])

        _evaluators[kernel.name] = evaluate
    out = np.zeros_like(x)
    _evaluators[kernel.name](x, out)
    return out


def _condition(kernel, x):
    """sum_k |c_k| |x|^k over the monomial coefficients of the piece holding x.

    Evaluating a piece in floating point loses up to a few eps times this sum; near
    |x| = 1 the terms of the inner pieces (coefficients up to 7.5) cancel to a value
    of order 0.01, so two correct evaluations in different operation orders (the
    Taichi function and the NumPy twin) may differ by about 1e-15 there.
    """
    a = np.abs(x)
    out = np.zeros_like(a)
    for j in range(kernel.support):
        t = np.linspace(j, j + 1, 22)[:-1]
        c = P.polyfit(t, kernel.weight_numpy(t), 9)
        piece = (a >= j) & (a < j + 1)
        out[piece] = P.polyval(a[piece], np.abs(c))
    return out


@pytest.mark.parametrize("name", KERNELS)
def test_taichi_function_matches_numpy_twin(name):
    kernel = REMESH_KERNELS[name]
    rng = np.random.default_rng(7)
    s = kernel.support
    x = np.ascontiguousarray(np.concatenate([
        rng.uniform(-s - 1, s + 1, 5000),
        np.arange(-s - 1, s + 2, dtype=float),        # nodes and breakpoints
        np.arange(-s - 1, s + 2) + 1e-12, np.arange(-s - 1, s + 2) - 1e-12,
    ]))
    taichi = _taichi_weights(kernel, x)
    numpy = kernel.weight_numpy(x)
    difference = np.abs(taichi - numpy)
    # identical outside the support and at the nodes, where both are exact
    exact = (np.abs(x) >= s) | (x == np.round(x))
    assert np.all(taichi[exact] == numpy[exact])
    # elsewhere within the round-off of the formula (2 eps per unit of its conditioning)
    bound = 2 * np.finfo(float).eps * _condition(kernel, x)
    assert np.all(difference <= bound), (
        f"{name}: Taichi and NumPy differ by {difference.max():.2e}, above round-off")
    # and to 1e-15 wherever the formula does not cancel
    calm = _condition(kernel, x) <= 4.0
    assert difference[calm].max() <= 1e-15
    if name == "lambda64":     # stored centred and factored: it cancels nowhere
        assert difference.max() <= 1e-15


def _taichi_stencil_weights(kernel, f):
    """kernel.stencil_weights at each fraction of f, through a one-line kernel."""
    key = ("stencil", kernel.name)
    if key not in _evaluators:
        weights = kernel.stencil_weights

        @ti.kernel
        def evaluate(f: ti.types.ndarray(), out: ti.types.ndarray()):
            for i in range(f.shape[0]):
                w = weights(f[i])
                for c in ti.static(range(kernel.width)):
                    out[i, c] = w[c]

        _evaluators[key] = evaluate
    out = np.zeros((len(f), kernel.width))
    _evaluators[key](f, out)
    return out


@pytest.mark.parametrize("name", KERNELS)
def test_stencil_weights_are_the_kernel_at_the_stencil_nodes(name):
    """The branch-free weights of a particle at fraction f past a node are W at its
    2 support nodes, f + support - 1 - c, to the round-off of the formula, and exact
    where a particle sits on its node."""
    kernel = REMESH_KERNELS[name]
    rng = np.random.default_rng(11)
    f = np.ascontiguousarray(np.concatenate([[0.0, 1e-12, 0.5, 1 - 1e-12],
                                             rng.uniform(0, 1, 3000)]))
    x = f[:, None] + (kernel.support - 1 - np.arange(kernel.width))[None, :]
    taichi = _taichi_stencil_weights(kernel, f)
    numpy = kernel.weight_numpy(x)
    assert np.array_equal(taichi[0], numpy[0])            # f = 0: (0, .., 1, .., 0)
    bound = 2 * np.finfo(float).eps * _condition(kernel, x)
    difference = np.abs(taichi - numpy)
    assert np.all(difference <= bound), (
        f"{name}: stencil weights off by {difference.max():.2e}, above round-off")
    assert np.abs(taichi.sum(axis=1) - 1).max() < 1e-14   # partition of unity
