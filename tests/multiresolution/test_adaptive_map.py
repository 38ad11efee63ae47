"""The adaptive global map (Eq. 32): B-spline evaluation, walls, motion, adaptation, guard."""

import logging

import numpy as np
import pytest

from taichi_mr.errors import SceneError
from taichi_mr.multiresolution.adaptive_map import (
    MONITORS, AdaptiveMap, MapAdaptation, MapGuard)

log = logging.getLogger(__name__)


def _wavy_1d(cells=8, amplitude=0.04):
    """A monotone, non-affine 1D map of [-1, 1]."""
    amap = AdaptiveMap([(-1, 1)], [cells])
    mu = amap.coefficients.copy()
    mu[:, 0] += amplitude * np.sin(np.pi * mu[:, 0]) + 0.3 * amplitude * np.cos(3 * mu[:, 0])
    return amap.with_coefficients(mu)


def _wavy_2d():
    amap = AdaptiveMap([(-1, 1), (0, 2)], [5, 6])
    mu = amap.coefficients.copy()
    x, y = mu[..., 0].copy(), mu[..., 1].copy()
    mu[..., 0] += 0.05 * np.sin(2 * x) * np.cos(y)
    mu[..., 1] += 0.04 * np.cos(x) * np.sin(3 * y)
    return amap.with_coefficients(mu)


@pytest.mark.parametrize("bounds, cells", [([(-1, 1)], [6]), ([(-1, 1), (0, 2)], [4, 7])])
def test_the_taichi_spline_sum_is_a_partition_of_unity_with_its_derivative(bounds, cells):
    """The kernel's basis sums to 1 (unit node values, walls not applied) and its
    derivative along each axis matches central differences of the sum."""
    amap = AdaptiveMap(bounds, cells)
    rng = np.random.default_rng(3)
    lo, hi = np.asarray(bounds, dtype=float).T
    points = lo + (hi - lo) * rng.random((500, len(cells)))
    ones = np.ones(amap.coefficient_shape[:-1] + (1,))
    assert np.allclose(amap._combine(ones, points), 1.0, rtol=0, atol=1e-14)
    values = rng.standard_normal(amap.coefficient_shape[:-1] + (1,))
    step = 1e-6
    for axis in range(len(cells)):
        shift = np.zeros(len(cells))
        shift[axis] = step
        numeric = (amap._combine(values, points + shift)
                   - amap._combine(values, points - shift)) / (2 * step)
        assert np.allclose(amap._combine(values, points, axis), numeric, rtol=0, atol=1e-7)


@pytest.mark.parametrize("bounds, cells", [([(-1, 1)], [6]), ([(-1, 1), (0, 2)], [4, 7])])
def test_identity_coefficients_give_the_identity_map(bounds, cells):
    amap = AdaptiveMap(bounds, cells)
    rng = np.random.default_rng(1)
    lo, hi = np.asarray(bounds, dtype=float).T
    xh = lo + (hi - lo) * rng.random((50, len(bounds)))
    assert np.allclose(amap.forward(xh), xh, atol=1e-14)
    assert np.allclose(amap.jacobian(xh), np.eye(len(bounds)), atol=1e-13)


@pytest.mark.parametrize("make", [_wavy_1d, _wavy_2d])
def test_jacobian_is_the_derivative_of_the_map(make):
    amap = make()
    rng = np.random.default_rng(2)
    lo, hi = amap.bounds.T
    xh = lo + (hi - lo) * (0.05 + 0.9 * rng.random((40, amap.dim)))
    h = 1e-6
    numeric = np.stack([(amap.forward(xh + h * e) - amap.forward(xh - h * e)) / (2 * h)
                        for e in np.eye(amap.dim)], axis=-1)
    assert np.allclose(amap.jacobian(xh), numeric, atol=1e-8)


def test_walls_stay_fixed_and_the_map_velocity_is_its_time_derivative():
    amap = _wavy_2d()
    lo, hi = amap.bounds.T
    t = np.linspace(0, 1, 9)
    for a in range(2):
        b = 1 - a
        for wall in (lo[a], hi[a]):
            pts = np.zeros((9, 2))
            pts[:, a] = wall
            pts[:, b] = lo[b] + (hi[b] - lo[b]) * t
            assert np.allclose(amap.forward(pts)[:, a], wall, atol=1e-14)
    velocity = amap.reflect(np.random.default_rng(3).normal(size=amap.coefficient_shape),
                            homogeneous=True)
    xh = np.array([[0.1, 0.7], [-0.8, 1.9], [0.95, 0.05]])
    dt = 1e-3
    numeric = (amap.moved(velocity, dt).forward(xh) - amap.forward(xh)) / dt
    assert np.allclose(amap.velocity(xh, velocity), numeric, atol=1e-12)


def test_transport_in_reference_space_follows_the_physical_motion_to_fourth_order():
    """F(x_hat(t + dt), t + dt) = x + dt u for a particle of constant velocity u."""
    amap = _wavy_1d()
    velocity = amap.reflect(0.3 * np.sin(2 * amap.coefficients), homogeneous=True)
    xh0 = np.linspace(-0.8, 0.8, 9)[:, None]
    u = 0.2 * np.cos(xh0)
    x0 = amap.forward(xh0)
    steps = [0.2, 0.1, 0.05, 0.025]
    errors = []
    for dt in steps:
        xh = amap.transport(xh0, u, velocity, dt)
        errors.append(np.abs(amap.moved(velocity, dt).forward(xh) - (x0 + dt * u)).max())
    rate = np.polyfit(np.log(steps), np.log(errors), 1)[0]
    log.info("transport: errors %s, rate = %.2f (expected 5: local error of RK4)", errors, rate)
    assert 4.5 < rate < 5.5


def test_inverse_undoes_the_map():
    amap = _wavy_1d()
    xh = np.linspace(-1, 1, 101)
    assert np.allclose(amap.inverse(amap.forward(xh[:, None])[:, 0]), xh, atol=1e-14)


def test_a_map_lattice_coarser_than_the_spline_support_is_refused():
    with pytest.raises(SceneError, match="fewer than the 4 a cubic B-spline spans"):
        AdaptiveMap([(-1, 1)], [3])


@pytest.mark.parametrize("monitor", sorted(MONITORS))
def test_fresh_map_equidistributes_the_monitor(monitor):
    """Without smoothing or cap, every control interval holds the same share of int M dx."""
    adaptation = MapAdaptation(monitor=monitor, alpha=20.0, smoothing=0, max_ratio=1e9)
    x = np.linspace(-1, 1, 20001)

    def monitor_at(points):
        ux = -40 * points * np.exp(-20 * points**2)        # u = exp(-20 x^2)
        uxx = (1600 * points**2 - 40) * np.exp(-20 * points**2)
        return adaptation.monitor_values(ux, uxx)

    fresh = adaptation.equidistributed(AdaptiveMap([(-1, 1)], [16]), monitor_at, 80)
    mu = fresh.coefficients[1:-1, 0]
    m = monitor_at(x)
    cumulative = np.concatenate([[0], np.cumsum(0.5 * (m[1:] + m[:-1]) * np.diff(x))])
    shares = np.diff(np.interp(mu, x, cumulative))
    spread = shares.max() / shares.min() - 1
    log.info("%s: shares spread %.2e, smallest interval %.3g", monitor, spread, np.diff(mu).min())
    assert spread < 1e-3
    assert np.diff(mu).min() < 0.5 * np.diff(mu).max()        # it did concentrate


def test_the_cap_bounds_the_interval_ratio():
    adaptation = MapAdaptation(alpha=100.0, smoothing=0, max_ratio=5.0)
    fresh = adaptation.equidistributed(
        AdaptiveMap([(-1, 1)], [16]), lambda x: adaptation.monitor_values(
            -40 * x * np.exp(-20 * x**2), 0 * x), 80)
    d = np.diff(fresh.coefficients[1:-1, 0])
    assert d.max() / d.min() < 5.0 * (1 + 1e-3)


@pytest.mark.parametrize("kwargs", [dict(alpha=-1.0), dict(relaxation_time=0.0),
                                    dict(flow_fraction=float("nan")), dict(max_ratio=0.5),
                                    dict(smoothing=-1), dict(monitor="hessian")])
def test_bad_adaptation_parameters_are_refused(kwargs):
    with pytest.raises(SceneError):
        MapAdaptation(**kwargs)


def test_guard_reports_fold_stretch_and_grading():
    guard = MapGuard(max_stretch=10.0, max_grading=0.3)
    xh = np.linspace(-1, 1, 129)
    amap = AdaptiveMap([(-1, 1)], [8])
    assert guard.violation(amap, xh) is None
    folded = amap.coefficients.copy()
    folded[5, 0], folded[6, 0] = folded[6, 0], folded[5, 0]
    assert "not positive" in guard.violation(amap.with_coefficients(folded), xh)
    squeezed = amap.coefficients.copy()
    squeezed[1:-1, 0] = np.tanh(2.5 * squeezed[1:-1, 0]) / np.tanh(2.5)
    assert "stretch" in guard.violation(amap.with_coefficients(squeezed), xh)
    assert "grading" in MapGuard(max_stretch=1e3, max_grading=0.01).violation(
        amap.with_coefficients(squeezed), xh)
