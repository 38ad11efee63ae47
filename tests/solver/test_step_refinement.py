"""Convergence with the time step refined with the spacing, and the floor a fixed step
leaves (docs/numerics.md, "Dimension-split remeshing"; docs/convergence.md).

At a fixed step a remeshed particle set stretched by delta = dt du/dx carries an
error independent of h, so the order in h is recovered only with dt proportional to h.
Checked on the inviscid Taylor-Green cell (periodic; both remeshing schemes) and on a
steady inviscid Gaussian vortex on every unbounded level kind (uniform, nested, and,
slow, mapped), each against its exact, steady field: M'4 and RK2, so second order.
"""

import math

import pytest

from taichi_mr import Scene, Simulation
from taichi_mr.studies.errors import exact_vorticity_errors, fitted_order


def taylor_green_error(n: int, dt: float, scheme: str = "tensor") -> float:
    """L2 error of the inviscid (steady) Taylor-Green cell on n x n nodes at t = 1, M'4,
    RK2, time step dt."""
    scene = {"discretization": {"h": 2 * math.pi / n, "remesh_scheme": scheme},
             "flow": {"viscosity": 0.0}, "domain": {"kind": "periodic"},
             "time": {"end": 1.0, "dt": dt},
             "initial": {"vortex": [{"kind": "taylor-green"}]}}
    with Simulation(scene) as sim:
        sim.run()
        return exact_vorticity_errors(sim)["l2"]


@pytest.mark.parametrize("scheme", ["tensor", "split"])
def test_taylor_green_with_dt_proportional_to_h_is_second_order(scheme):
    """dt = 4 h / pi (0.25 at n = 32): measured orders 1.96 (tensor) and 1.95 (split)
    over n = 32, 64, 128."""
    sizes = (32, 64, 128)
    spacings = [2 * math.pi / n for n in sizes]
    errors = [taylor_green_error(n, 4 * h / math.pi, scheme) for n, h in zip(sizes, spacings)]
    rate = fitted_order(spacings, errors)
    print(f"taylor-green {scheme}, dt ~ h: errors {errors}, rate = {rate:.2f} (expected 2)")
    assert rate >= 1.9


def test_a_fixed_step_leaves_a_floor_that_falls_with_the_step():
    """At dt = 0.25 the error is about the same at n = 256 and 512 (7.3e-2 and 6.1e-2:
    the floor, independent of h); halving dt lowers it 7.9x at n = 256 (to 9.3e-3), as
    the stretched-set beat of M'4, of order delta^3, predicts over a run of remeshes
    (6x in the 1D check of docs/numerics.md)."""
    coarse, fine = taylor_green_error(256, 0.25), taylor_green_error(512, 0.25)
    assert 0.5 <= fine / coarse <= 2.0, (coarse, fine)
    halved = taylor_green_error(256, 0.125)
    assert coarse / halved >= 4.0, (coarse, halved)


STEADY = {"time": {"end": 1.0}, "discretization": {"h": 0.04, "remesh_kernel": "mp4"},
          "domain": {"capacity": 512}, "flow": {"viscosity": 0.0},
          "initial": {"vortex": [{"kind": "gaussian", "center": [0.013, -0.007],
                                  "core": 0.2, "circulation": 1.0}]}}
SPACINGS = (0.04, 0.02, 0.01)


def steady_vortex_error(h: float, kind: str) -> float:
    """L2 error at t = 1 of the steady Gaussian vortex (core 0.2) at finest spacing h
    with dt = 2.5 h on a level of ``kind``: uniform; nested, two levels, the refine
    tolerance falling like h^2 with the error it bounds; mapped (the default map)."""
    overrides = {"discretization.h": h, "time.dt": 2.5 * h}
    if kind == "nested":
        scale = (h / 0.02) ** 2
        overrides |= {"multiresolution.mode": "amr", "multiresolution.levels": 2,
                      "discretization.h": 2 * h, "domain.capacity": 256,
                      "multiresolution.refine_tolerance": 1e-3 * scale,
                      "multiresolution.coarsen_tolerance": 2.5e-4 * scale}
    elif kind == "mapped":
        overrides |= {"multiresolution.mode": "mapped"}
    with Simulation(Scene.from_dict(STEADY, overrides=overrides, lenient=True)) as sim:
        sim.run()
        return exact_vorticity_errors(sim)["l2"]


@pytest.mark.parametrize("kind", ["uniform", "nested",
                                  pytest.param("mapped", marks=pytest.mark.slow)])
def test_a_steady_vortex_with_dt_proportional_to_h_is_second_order(kind):
    """Measured orders 2.70 (uniform), 2.70 (nested), 2.61 (mapped: 58 s)."""
    errors = [steady_vortex_error(h, kind) for h in SPACINGS]
    rate = fitted_order(SPACINGS, errors)
    print(f"steady gaussian, {kind}, dt ~ h: errors {errors}, rate = {rate:.2f} (expected 2)")
    assert rate >= 1.9
