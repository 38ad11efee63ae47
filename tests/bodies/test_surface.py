"""The bodies' wall distributions (taichi_mr/bodies/surface.py).

The pressure of the total head: on a steady Gaussian vortex, whose pressure is the
exact quadrature of u_theta^2 / r, it converges at the fourth order of its
differences. On the impulsively started cylinder (run in a child process, see
tests/bodies/runs.py) the integrals of the wall distributions give the penalization's
drag, the closer the finer the lattice, and the boundary layer's vorticity has the
sign of the flow around the body; the run-folder test of test_bodies.py checks the
CSV's columns and the symmetry of a flow symmetric about the stream's axis.
"""

import math

import numpy as np
import pytest
from scipy.integrate import quad

from taichi_mr.bodies.surface import total_head
from taichi_mr.studies.errors import fitted_order
from taichi_mr.velocity.freespace import FreeSpaceSolver

from .runs import measure

CORE, CIRCULATION = 0.2, 1.0


def exact_pressure(r: float) -> float:
    """p(r) = -int_r^inf u_theta^2 / s ds of the Gaussian vortex (zero at infinity)."""
    def integrand(s):
        speed = CIRCULATION * -math.expm1(-s * s / CORE**2) / (2 * math.pi * s)
        return speed * speed / s
    return -quad(integrand, r, math.inf, limit=200)[0]


def vortex_pressure_error(h: float) -> float:
    """Largest error of the total-head pressure on nodes within 0.8 of the vortex's
    centre (off the nodes), relative to the largest exact pressure there."""
    n = int(round(2.4 / h)) + 1
    x = (np.arange(n) - n // 2) * h + 0.013
    X, Y = np.meshgrid(x, x - 0.02, indexing="ij")
    omega = CIRCULATION / (math.pi * CORE**2) * np.exp(-(X**2 + Y**2) / CORE**2)
    solver = FreeSpaceSolver(h)
    work = solver.workspace(n, n)
    work[:] = omega
    u, v = (np.ascontiguousarray(c[:n, :n]) for c in solver.velocity(work, n, n))
    zero = np.zeros_like(u)
    pressure = total_head(omega, u, v, zero, zero, solver) - 0.5 * (u**2 + v**2)
    r = np.hypot(X, Y)
    near = np.nonzero(r < 0.8)
    pick = tuple(k[::23] for k in near)
    exact = np.array([exact_pressure(float(s)) for s in r[pick]])
    return float(np.abs(pressure[pick] - exact).max() / np.abs(exact).max())


def test_the_total_head_gives_a_vortexs_pressure_at_fourth_order():
    """Measured 1.2e-3, 1.3e-4 and 9.0e-6 of the largest pressure at h = 0.04, 0.02,
    0.01 (order 3.6)."""
    spacings = [0.04, 0.02, 0.01]
    errors = [vortex_pressure_error(h) for h in spacings]
    rate = fitted_order(spacings, errors)
    print(f"gaussian vortex pressure: errors {errors}, rate = {rate:.2f} (expected 4)")
    assert errors[-1] <= 2e-5
    assert rate >= 3.3


def surface_gaps(rows) -> list:
    """(T, surface drag / penalization drag - 1) of the rows of a surface run."""
    return [(2 * r["time"], (r["pressure_drag"] + r["friction_drag"]) / r["drag"] - 1)
            for r in rows]


def test_the_wall_integrals_give_the_penalizations_drag():
    """D / 64, Lagrangian CFL 0.05, Re = 550: at T = 2 the pressure and friction
    integrals around the wall give the penalization's drag to 0.49% (measured), and
    the boundary layer on the upper front of the body turns clockwise."""
    rows = measure("surface", "64", "0.05", "1.0")["rows"]
    T, gap = surface_gaps(rows)[-1]
    assert abs(gap) <= 0.02, (T, gap)
    assert rows[-1]["upper_front_vorticity"] < 0


@pytest.mark.slow
def test_the_wall_integrals_converge_to_the_penalizations_drag():
    """D / 128, the scene's step: within 0.7% at T = 0.5, 1 and 2 (measured -0.4%,
    +0.7%, +0.7%; at D / 32: -19%, -7.7%, -1.4%, the early boundary layer spanning
    few spacings)."""
    for T, gap in surface_gaps(measure("surface", "128", "0.025", "1.0")["rows"]):
        assert abs(gap) <= 0.015, (T, gap)
