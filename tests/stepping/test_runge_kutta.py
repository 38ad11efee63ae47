"""Runge-Kutta tableaux: fitted order of convergence, stability interval, sub-steps.

Every registered scheme is integrated on y' = -y + sin(t) (exact solution known) with
20, 40, 80 and 160 steps; the order is the least-squares slope of log(error) against
log(dt) over all four points (not only the last pair). The end time is 1: at t = 2
the leading error coefficient of rk4 on this problem happens to pass through zero (the
error changes sign between 10 and 20 steps), which would make the fit see the next
term; the test checks that the error keeps one sign, so that cannot go unnoticed.
"""

import functools
import math

import numpy as np
import pytest

from taichi_mr.stepping.runge_kutta import RUNGE_KUTTA, RungeKutta
from taichi_mr.stepping.timestep import diffusion_substeps, lagrangian_dt
from taichi_mr.errors import NumericalError

SCHEMES = sorted(RUNGE_KUTTA)
STEPS = (20, 40, 80, 160)
T_END = 1.0
Y0 = 1.0

# Largest y with |R(-y)| <= 1 for the stability polynomial R(z) = sum_{k<=s} z^k / k!
# of an s-stage scheme of order s (s <= 4): the real root of R(-y) = +-1.
KNOWN_STABILITY = {"rk2": 2.0, "rk3": 2.512745326618, "rk4": 2.785293563405}


@functools.lru_cache(maxsize=None)
def _bound(name):
    return RUNGE_KUTTA[name].stability_bound()


def _rhs(t, y):
    return -y + np.sin(t)


def _exact(t):
    return (Y0 + 0.5) * np.exp(-t) + 0.5 * (np.sin(t) - np.cos(t))


def fitted_order(scheme: RungeKutta) -> float:
    dts, errors = [], []
    for n in STEPS:
        y = scheme.integrate(_rhs, np.array([Y0]), 0.0, T_END, n)
        dts.append(T_END / n)
        errors.append(y[0] - _exact(T_END))
    slope, _ = np.polyfit(np.log(dts), np.log(np.abs(errors)), 1)
    return float(slope), errors


@pytest.mark.parametrize("name", SCHEMES)
def test_convergence_order(name):
    scheme = RUNGE_KUTTA[name]
    rate, errors = fitted_order(scheme)
    print(f"{name}: rate = {rate:.3f} (expected {scheme.order})")
    # the finest error is far above round-off, so the fit measures truncation, and the
    # errors keep one sign (the leading term dominates at every resolution)
    assert min(np.abs(errors)) > 1e-12      # round-off is about 160 eps
    assert len(set(np.sign(errors))) == 1
    assert scheme.order - 0.2 <= rate <= scheme.order + 0.5


@pytest.mark.parametrize("name", SCHEMES)
def test_tableau_is_consistent(name):
    """Row sums give c, weights sum to one, and the order conditions up to the order."""
    s = RUNGE_KUTTA[name]
    a, b, c = s.a, s.b, s.c
    assert np.allclose(a.sum(axis=1), c, atol=1e-15)
    assert b.sum() == pytest.approx(1.0, abs=1e-15)
    conditions = {1: [b.sum() - 1]}
    conditions[2] = [b @ c - 1 / 2]
    conditions[3] = [b @ c**2 - 1 / 3, b @ a @ c - 1 / 6]
    conditions[4] = [b @ c**3 - 1 / 4, b @ (c * (a @ c)) - 1 / 8, b @ a @ c**2 - 1 / 12,
                     b @ a @ a @ c - 1 / 24]
    for order in range(1, s.order + 1):
        assert np.abs(conditions[order]).max() < 1e-14, f"{name}: order {order} condition"
    if s.order < 4:
        # the next order's conditions fail (the declared order is tight)
        assert np.abs(conditions[s.order + 1]).max() > 1e-3


@pytest.mark.parametrize("name", SCHEMES)
def test_stability_bound(name):
    scheme = RUNGE_KUTTA[name]
    bound = _bound(name)
    assert bound == pytest.approx(KNOWN_STABILITY[name], abs=1e-3)
    # check it against the stability function directly: |R(-y)| <= 1 up to the bound
    ones = np.ones(scheme.stages)
    eye = np.eye(scheme.stages)
    R = lambda y: 1 - y * scheme.b @ np.linalg.solve(eye + y * scheme.a, ones)  # noqa: E731
    assert all(abs(R(y)) <= 1 + 1e-12 for y in np.linspace(0, bound, 500))
    assert abs(R(bound + 2e-3)) > 1


def test_known_stability_values_are_the_roots():
    """The table above is the root of the Taylor stability polynomial (independently)."""
    for stages, value in ((2, 2.0), (3, KNOWN_STABILITY["rk3"]), (4, KNOWN_STABILITY["rk4"])):
        R = sum((-value) ** k / math.factorial(k) for k in range(stages + 1))
        assert abs(abs(R) - 1) < 1e-10


@pytest.mark.parametrize("name", SCHEMES)
@pytest.mark.parametrize("dt, rate", [(0.1, 50.0), (1.0, 2.0), (0.01, 1234.5), (3.0, 0.3)])
def test_diffusion_substeps_keep_steps_stable(name, dt, rate):
    scheme = RUNGE_KUTTA[name]
    bound = _bound(name)
    n = diffusion_substeps(dt, rate, bound)
    assert n >= 1
    assert (dt / n) * rate <= 0.9 * bound * (1 + 1e-12)
    if n > 1:
        # and it is the fewest sub-steps that do so
        assert (dt / (n - 1)) * rate > 0.9 * bound
    # sub-stepping y' = -rate y with this scheme does not amplify the solution
    y = scheme.integrate(lambda t, y: -rate * y, np.array([1.0]), 0.0, dt, n)
    assert abs(y[0]) <= 1.0


def test_diffusion_substeps_edge_cases():
    assert diffusion_substeps(0.0, 10.0, 2.0) == 1
    assert diffusion_substeps(-1.0, 10.0, 2.0) == 1
    assert diffusion_substeps(1.0, 0.0, 2.0) == 1
    assert diffusion_substeps(1.0, 1.0, 2.0) == 1                       # 1 <= 1.8
    assert diffusion_substeps(1.0, 1.8, 2.0) == 1                       # on the bound
    assert diffusion_substeps(1.0, 1.81, 2.0) == 2
    assert diffusion_substeps(1.0, 1.0, 2.0, safety=0.4) == 2
    # the count grows linearly with the rate (stiff fine levels)
    assert diffusion_substeps(1.0, 180.0, 2.0) == 100


def test_lagrangian_dt():
    assert lagrangian_dt(4.0, 0.5) == 0.125
    assert lagrangian_dt(0.0, 0.5) == math.inf
    with pytest.raises(NumericalError):
        lagrangian_dt(float("nan"), 0.5)
    with pytest.raises(NumericalError):
        lagrangian_dt(float("inf"), 0.5)
