"""Runge-Kutta-Legendre super-steps (taichi_mr.stepping.legendre) against their
published properties (Meyer, Balsara & Aslam 2014): |R(z)| <= 1 on
[-(s^2 + s - 2) / 2, 0], second order, conservation of a conservative operator; and
PSE by RKL2 against the exact Lamb-Oseen vortex, on uniform, nested and mapped levels."""

import math

import numpy as np
import pytest

from taichi_mr import Simulation, load_scene
from taichi_mr.studies.errors import exact_vorticity_errors
from taichi_mr.stepping.legendre import rkl2_integrate, rkl2_stages, rkl2_step


def amplification(z, s: int) -> float:
    """R(z) of s stages: one step of dy/dt = z y from y = 1 with tau = 1."""
    return float(rkl2_step(np.array([1.0]), lambda y: z * y, 1.0, s)[0])


@pytest.mark.parametrize("s", [2, 3, 5, 10, 40])
def test_stable_on_the_published_interval_and_not_beyond(s):
    edge = (s * s + s - 2) / 2
    values = [abs(amplification(z, s)) for z in np.linspace(-edge, 0.0, 4001)]
    assert max(values) <= 1 + 1e-10
    if s >= 5:      # beyond the edge the polynomial grows at once
        assert abs(amplification(-1.1 * edge, s)) > 1


@pytest.mark.parametrize("s", [2, 4, 9])
def test_second_order(s):
    """Local error of y' = -y against exp(-tau) falls as tau^3."""
    errors = [abs(amplification(-tau, s) - math.exp(-tau)) for tau in (0.02, 0.01)]
    assert math.log2(errors[0] / errors[1]) == pytest.approx(3.0, abs=0.1)


def test_stages_are_the_fewest_that_are_stable():
    for dt, rate in ((0.1, 1.0), (1.0, 50.0), (3.0, 1e4), (0.0, 5.0)):
        s = rkl2_stages(dt, rate, safety=0.9)
        assert s >= 2 and dt * rate <= 0.9 * (s * s + s - 2) / 2 + 1e-12
        if s > 2:
            assert dt * rate > 0.9 * ((s - 1) ** 2 + (s - 1) - 2) / 2


def test_a_stiff_step_of_the_lattice_laplacian_keeps_the_sum_and_follows_the_exponential():
    """Periodic 1D lattice Laplacian at nu dt / h^2 = 50, a Gaussian: the sum is kept to
    round-off and the result is within 1e-3 of exp(dt L) y0 (eigen-decomposition)."""
    n, h, nu, dt = 200, 0.02, 1.0, 0.02
    laplacian = (np.roll(np.eye(n), 1, 0) + np.roll(np.eye(n), -1, 0) - 2 * np.eye(n)) * nu / h**2
    x = (np.arange(n) - n / 2) * h
    y0 = np.exp(-x**2 / 0.08)
    values, vectors = np.linalg.eigh(laplacian)
    exact = vectors @ (np.exp(dt * values) * (vectors.T @ y0))
    y, evaluations = rkl2_integrate(y0, lambda y: laplacian @ y, dt, np.abs(values).max())
    assert abs(y.sum() - y0.sum()) <= 1e-13 * y0.sum()
    assert np.abs(y - exact).max() <= 1e-3 * exact.max()
    explicit = 2 * math.ceil(dt * np.abs(values).max() / (0.9 * 2))      # RK2 sub-steps
    assert evaluations < explicit / 2


def lamb_oseen_scene(integrator: str, mode: str = "uniform") -> dict:
    """The stiff Lamb-Oseen vortex (nu = 1, core 0.2, h = 0.02) for one step."""
    scene = {"discretization": {"h": 0.02, "pse_integrator": integrator},
             "flow": {"viscosity": 1.0}, "time": {"end": 0.02},
             "initial": {"vortex": [{"kind": "lamb-oseen", "core": 0.2}]}}
    scene["discretization"]["diffusion"] = "pse"
    if mode == "amr":
        scene["multiresolution"] = {"mode": "amr", "levels": 2}
        scene["discretization"]["h"] = 0.04
        scene["flow"]["viscosity"] = 0.1
    return scene


@pytest.mark.parametrize("mode", ["uniform", "amr"])
def test_pse_by_rkl2_is_as_accurate_as_substeps_against_lamb_oseen(mode):
    """One step at nu dt / h^2 = 50 (uniform) or a step on two nested levels: RKL2's
    error against the exact vortex within 10% of the explicit sub-steps', the
    circulation kept."""
    results = {}
    for integrator in ("substeps", "rkl2"):
        with Simulation(lamb_oseen_scene(integrator, mode)) as sim:
            start = sim.diagnostics()["circulation"]
            sim.run()
            results[integrator] = exact_vorticity_errors(sim)["relative_max"]
            assert sim.diagnostics()["circulation"] == pytest.approx(start, rel=1e-12)
    assert results["rkl2"] <= 1.1 * results["substeps"], results
    assert results["substeps"] < 5e-3


def test_anisotropic_pse_by_rkl2_on_a_mapped_level():
    """The scene lamb-oseen-mapped at nu = 0.05 (nine RK4 sub-steps a step): RKL2's
    error against the exact vortex within 10% of the sub-steps' (measured 5.31e-3
    against 5.11e-3 of the peak)."""
    errors = {}
    for integrator in ("substeps", "rkl2"):
        scene = load_scene("lamb-oseen-mapped", {"flow.viscosity": 0.05,
                                                 "discretization.pse_integrator": integrator})
        with Simulation(scene) as sim:
            sim.run()
            errors[integrator] = exact_vorticity_errors(sim)["relative_max"]
    assert errors["rkl2"] <= 1.1 * errors["substeps"], errors
    assert errors["substeps"] < 1e-2
