"""Convergence of the uniform remeshed vortex method against exact solutions.

Each test sweeps at least three spacings, fits the order by least squares over all of
them, prints ``rate = x (expected y)`` and asserts fitted >= expected - 0.3.
"""

import math

import pytest

from taichi_mr import Simulation
from taichi_mr.studies.errors import exact_vorticity_errors, fitted_order


def run_error(scene):
    with Simulation(scene) as sim:
        sim.run()
        return exact_vorticity_errors(sim)


@pytest.mark.parametrize("kernel, expected", [("mp4", 2.0), ("mp6", 4.0), ("lambda64", 6.0)])
def test_perlman_patch_order(kernel, expected):
    """The Perlman patch is a steady Euler solution: the error is the method's alone."""
    spacings = [0.1, 0.05, 0.025]
    errors = []
    for h in spacings:
        scene = {"discretization": {"h": h, "remesh_kernel": kernel},
                 "time": {"end": 1.0, "dt": 0.05, "scheme": "rk4"},
                 "initial": {"vortex": [{"kind": "perlman"}]}}
        errors.append(run_error(scene)["l2"])
    rate = fitted_order(spacings, errors)
    print(f"perlman {kernel}: errors {errors}, rate = {rate:.2f} (expected {expected})")
    assert rate >= expected - 0.3


def test_lamb_oseen_viscous_order():
    """Viscous Lamb-Oseen vortex: PSE and remeshing together, second order."""
    spacings = [0.1, 0.05, 0.025]
    errors = []
    for h in spacings:
        scene = {"discretization": {"h": h}, "flow": {"viscosity": 0.01},
                 "time": {"end": 1.0, "dt": 0.1},
                 "initial": {"vortex": [{"kind": "lamb-oseen", "core": 0.3}]}}
        errors.append(run_error(scene)["l2"])
    rate = fitted_order(spacings, errors)
    print(f"lamb-oseen: errors {errors}, rate = {rate:.2f} (expected 2)")
    assert rate >= 1.8


def test_taylor_green_decay_rate():
    """In a periodic box the enstrophy decays like exp(-4 nu k^2 t); the rate error
    converges at second order."""
    nu = 0.05
    spacings = [2 * math.pi / n for n in (16, 32, 64)]
    rate_errors = []
    for h in spacings:
        scene = {"discretization": {"h": h}, "flow": {"viscosity": nu},
                 "domain": {"kind": "periodic"}, "time": {"end": 1.0, "dt": 0.05},
                 "initial": {"vortex": [{"kind": "taylor-green"}]}}
        with Simulation(scene) as sim:
            e0 = sim.diagnostics()["enstrophy"]
            sim.run()
            e1 = sim.diagnostics()["enstrophy"]
            measured = -math.log(e1 / e0) / (4 * sim.time)
        rate_errors.append(abs(measured / nu - 1))
    rate = fitted_order(spacings, rate_errors)
    print(f"taylor-green decay: relative errors {rate_errors}, rate = {rate:.2f} (expected 2)")
    assert rate >= 1.7
    assert rate_errors[-1] < 5e-3
