"""Dimension-split remeshing on nested levels (``discretization.remesh_scheme =
"split"`` with ``multiresolution.mode = "amr"``): every level takes the split sweeps in
its own box's midpoint velocity, so the hierarchy is the uniform split scheme wherever
its finest level holds the flow.

Checked against the exact steady Gaussian vortex (the split form holds it better than
the tensor product, on nested levels as on a uniform one, with the same error), and on
a pair of unequal vortices against the uniform split run at the finest spacing: the
same field, the same second-order drift of the linear impulse (tests/operators/
test_split_remesh.py), circulation to round-off.
"""

import numpy as np
import pytest

import taichi_mr as tm
from taichi_mr.studies.errors import exact_vorticity_errors

NESTED = {"multiresolution.mode": "amr", "multiresolution.levels": 2,
          "multiresolution.refine_tolerance": 1e-3, "domain.capacity": 256}
STEADY = {
    "description": "an inviscid Gaussian vortex, steady, off the lattice's nodes",
    "time": {"end": 1.0, "lagrangian_cfl": 0.25},
    "discretization": {"h": 0.02, "remesh_kernel": "mp4"},
    "domain": {"capacity": 256},
    "flow": {"viscosity": 0.0},
    "initial": {"vortex": [{"kind": "gaussian", "center": [0.013, -0.007], "core": 0.2,
                            "circulation": 1.0}]},
}
PAIR = {
    "description": "two unequal vortices: no symmetry keeps the impulse",
    "time": {"end": 0.3, "lagrangian_cfl": 0.1},
    "discretization": {"h": 0.01, "remesh_kernel": "mp6", "remesh_scheme": "split"},
    "domain": {"capacity": 512},
    "flow": {"viscosity": 0.0},
    "initial": {"vortex": [
        {"kind": "gaussian", "center": [0.0, 0.0], "core": 0.1, "circulation": 1.0},
        {"kind": "gaussian", "center": [0.6, 0.1], "core": 0.2, "circulation": 2.0}]},
}


def nested(data: dict, overrides=None) -> tm.Scene:
    """The scene on two nested levels whose finest has the scene's spacing."""
    scene = tm.Scene.from_dict(data, overrides=overrides)
    return scene.with_overrides({**NESTED, "discretization.h": 2 * scene.get("discretization.h")})


@pytest.fixture(scope="module")
def steady():
    """Errors against the exact (initial) field at t = 1 per (scheme, mode)."""
    out = {}
    for scheme in ("split", "tensor"):
        uniform = tm.Scene.from_dict(STEADY, overrides={"discretization.remesh_scheme": scheme})
        for mode, scene in (("uniform", uniform),
                            ("nested", nested(STEADY, {"discretization.remesh_scheme": scheme}))):
            with tm.Simulation(scene) as sim:
                sim.run()
                out[scheme, mode] = exact_vorticity_errors(sim)
    return out


@pytest.mark.parametrize("mode", ["uniform", "nested"])
def test_split_holds_a_steady_vortex_better_than_the_tensor_product(steady, mode):
    """Rotation is where the split form is exact and the tensor product is not:
    measured 4.0e-3 against 1.67e-2 of the peak on both kinds of level."""
    split, tensor = steady["split", mode]["relative_max"], steady["tensor", mode]["relative_max"]
    assert split <= 0.5 * tensor, (split, tensor)


def test_nested_split_has_the_uniform_error_where_the_finest_level_holds_the_core(steady):
    """The finest level holds the whole core: the nested run's errors (its L2 on the
    finest nodes) are the uniform run's at that spacing (measured equal to 1e-10)."""
    for norm in ("l2", "max"):
        ratio = steady["split", "nested"][norm] / steady["split", "uniform"][norm]
        assert abs(ratio - 1) <= 1e-6, (norm, ratio)


def finest_field(sim) -> tuple:
    """(i0, j0, values) of the vorticity on nodes of spacing h over its support, the
    node indices counted from the origin."""
    x, y, values = sim.model.lattice_vorticity()
    h = sim.model.levels[-1].h if hasattr(sim.model, "levels") else sim.model.h
    return int(round(x[0, 0] / h)), int(round(y[0, 0] / h)), values


def largest_difference(a, b) -> float:
    """max |a - b| over the union of the two fields' nodes, relative to max |b|."""
    i0, j0 = min(a[0], b[0]), min(a[1], b[1])
    nx = max(a[0] + a[2].shape[0], b[0] + b[2].shape[0]) - i0
    ny = max(a[1] + a[2].shape[1], b[1] + b[2].shape[1]) - j0
    grid = np.zeros((nx, ny))
    grid[a[0] - i0:a[0] - i0 + a[2].shape[0], a[1] - j0:a[1] - j0 + a[2].shape[1]] += a[2]
    grid[b[0] - i0:b[0] - i0 + b[2].shape[0], b[1] - j0:b[1] - j0 + b[2].shape[1]] -= b[2]
    return float(np.abs(grid).max() / np.abs(b[2]).max())


@pytest.fixture(scope="module")
def pair():
    """(start diagnostics, end diagnostics, field) of the pair per mode."""
    out = {}
    for mode, scene in (("uniform", tm.Scene.from_dict(PAIR)), ("nested", nested(PAIR))):
        with tm.Simulation(scene) as sim:
            start = sim.diagnostics()
            sim.run()
            out[mode] = (start, sim.diagnostics(), finest_field(sim))
    return out


def test_nested_split_keeps_circulation(pair):
    start, end, _ = pair["nested"]
    assert abs(end["circulation"] / start["circulation"] - 1) <= 1e-12


def test_nested_split_is_the_uniform_split_scheme(pair):
    """The field within 1.5e-3 of the peak of the uniform split run at the finest
    spacing (measured 8.1e-4; the tensor product on both: 7.0e-4), and the linear
    impulse's drift (a time error of the split scheme, 1.1e-5 of the circulation
    here) the uniform run's within 1% (measured 5e-5 of it): both solve the same
    frozen midpoint field."""
    difference = largest_difference(pair["nested"][2], pair["uniform"][2])
    assert difference <= 1.5e-3, difference
    drifts = {}
    for mode, (start, end, _) in pair.items():
        drifts[mode] = np.array([end[k] - start[k] for k in ("linear_impulse_x",
                                                             "linear_impulse_y")])
    assert np.abs(drifts["uniform"]).max() > 1e-6 * abs(pair["uniform"][0]["circulation"])
    assert np.abs(drifts["nested"] - drifts["uniform"]).max() <= \
        0.01 * np.abs(drifts["uniform"]).max()
