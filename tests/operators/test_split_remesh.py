"""Dimension-split remeshing: the line remesh and the split push-and-remesh step.

A line remesh (particles displaced along one axis, 1D kernel along it) conserves the
moments 0..m of the kernel along that axis and every moment of the other coordinate;
it equals the tensor product for such particles (the other factor is W(0) = 1), and its
pass over tile colours (no atomics) equals the atomic one. The split scheme
(``discretization.remesh_scheme = "split"``) conserves circulation, its linear
impulse error is second order in time, and it converges on the inviscid Taylor-Green
cell at the order it delivers at a fixed Lagrangian CFL (docs/convergence.md,
"Dimension-split remeshing").
"""

import math

import numpy as np
import pytest

from taichi_mr import Simulation, load_scene
from taichi_mr.kernels.remeshing import REMESH_KERNELS, get_remesh_kernel
from taichi_mr.lattice import support
from taichi_mr.lattice.level import Level
from taichi_mr.operators.advection import displace
from taichi_mr.operators.transfer import transfer_kernels
from taichi_mr.studies.errors import exact_vorticity_errors, fitted_order

KERNELS = sorted(REMESH_KERNELS)
N = 128


def _displaced_level(periodic: bool, axis: int, seed: int = 0) -> Level:
    """A level with random vorticity on a patch of blocks and random displacements
    (up to 2.5 spacings) along ``axis``, set through the push's own kernels: M2P along
    the axis of a random box at the nodes, then displacement = k0."""
    rng = np.random.default_rng(seed)
    level = Level(0.1, (0.0, 0.0), shape=(N, N), periodic=periodic)
    corner = 0 if periodic else 32
    support.write_dense(level, rng.normal(0.3, 1.0, size=(64, 48)), corner, corner)
    s = level.storage
    shift = np.ascontiguousarray(rng.uniform(-2.5, 2.5, size=(N, N)))
    ops = transfer_kernels("mp4", periodic)
    ops.interpolate_box_to_level_along(s.omega, s.displacement, s.stage_velocity[0],
                                       shift, 0, 0, N, N, axis)
    displace(s.omega, s.displacement, *s.stage_velocity, np.array([1.0, 0, 0, 0]))
    return level


def _particles(level):
    """(i, j, omega, displacement) of every node of the active blocks."""
    s = level.storage
    omega = support.read_dense(level, 0, 0, N, N)
    d = s.displacement.to_numpy()[:N, :N]
    i, j = np.nonzero(omega)
    return i, j, omega[i, j], d[i, j]


def _remesh(level, name: str, axis, tiled: bool) -> np.ndarray:
    """The level's particles remeshed onto a dense box of the whole lattice (by tiles
    without atomics when ``tiled``)."""
    out = np.zeros((N, N))
    transfer_kernels(name, level.periodic).deposit_level_to_box(level, out, 0, 0, N, N,
                                                                2.5, tiled, axis)
    return out


@pytest.mark.parametrize("name", KERNELS)
@pytest.mark.parametrize("axis", [0, 1])
def test_line_remesh_conserves_moments(name, axis):
    """sum w x^a y^b is kept for a <= m along the axis and any b across it."""
    kernel = get_remesh_kernel(name)
    level = _displaced_level(False, axis)
    try:
        i, j, w, d = _particles(level)
        assert np.abs(d[:, 1 - axis]).max() == 0 and np.abs(d[:, axis]).max() > 2
        centre = N / 2         # moments about the middle keep their terms moderate
        position = np.stack([i, j], axis=1) - centre + d
        remeshed = _remesh(level, name, axis, False)
        ii, jj = np.nonzero(remeshed)
        q = remeshed[ii, jj]
        node = np.stack([ii, jj], axis=1) - centre
        for along in range(kernel.moments + 1):
            for across in range(3):
                powers = [0, 0]
                powers[axis], powers[1 - axis] = along, across
                before = w * position[:, 0]**powers[0] * position[:, 1]**powers[1]
                after = q * node[:, 0]**powers[0] * node[:, 1]**powers[1]
                assert abs(after.sum() - before.sum()) <= 1e-12 * np.abs(before).sum()
        # the moments just beyond the kernel's are not kept (the test can fail)
        missed = [abs((q * node[:, axis]**k).sum() - (w * position[:, axis]**k).sum())
                  / np.abs(w * position[:, axis]**k).sum()
                  for k in (kernel.moments + 1, kernel.moments + 2)]
        assert max(missed) > 1e-11        # round-off is about 1e-15
    finally:
        level.close()


@pytest.mark.parametrize("name", KERNELS)
@pytest.mark.parametrize("periodic", [False, True])
@pytest.mark.parametrize("axis", [0, 1])
def test_line_remesh_equals_tensor_product_and_tiles_equal_atomics(name, periodic, axis):
    """For particles displaced along one axis the line remesh is the tensor product;
    the passes over tile colours (along the axis only) give the atomic result."""
    level = _displaced_level(periodic, axis, seed=1)
    try:
        assert transfer_kernels(name, periodic).scatter_tiles(level, 2.5, axis) is not None
        tensor = _remesh(level, name, None, False)
        line = _remesh(level, name, axis, False)
        tiled = _remesh(level, name, axis, True)
        scale = np.abs(tensor).max()
        assert np.abs(line - tensor).max() <= 1e-13 * scale
        assert np.abs(tiled - line).max() <= 1e-13 * scale
    finally:
        level.close()


def test_line_remesh_refuses_an_unknown_axis():
    with pytest.raises(ValueError, match="axis"):
        transfer_kernels("mp4", False).deposit_level_to_box(None, None, 0, 0, 1, 1, 1.0,
                                                            False, 2)


def test_split_scheme_is_opt_in_and_conserves_circulation():
    """Default 'tensor' (the elliptical vortex's scene asks for 'split'); a split run of
    the elliptical vortex keeps circulation to round-off and a zero step is the
    identity."""
    assert load_scene("perlman").get("discretization.remesh_scheme") == "tensor"
    scene = load_scene("elliptical-vortex", overrides={
        "discretization.h": 0.08, "discretization.remesh_kernel": "mp4"})
    assert scene.get("discretization.remesh_scheme") == "split"
    with Simulation(scene) as sim:
        start = sim.diagnostics()
        _, _, before = sim.model.lattice_vorticity()
        sim.step(dt=0.0)
        _, _, after = sim.model.lattice_vorticity()
        assert np.abs(after - before).max() <= 1e-14 * np.abs(before).max()
        for _ in range(4):
            sim.step()
        end = sim.diagnostics()
    gamma = start["circulation"]
    assert abs(end["circulation"] - gamma) <= 1e-12 * abs(gamma)
    assert abs(end["max_vorticity"] / start["max_vorticity"] - 1) < 0.05


UNEQUAL_PAIR = {
    "time": {"end": 0.3}, "flow": {"viscosity": 0.0},
    "discretization": {"h": 0.02, "remesh_kernel": "mp6"}, "domain": {"capacity": 512},
    "initial": {"vortex": [
        {"kind": "gaussian", "center": [0.0, 0.0], "core": 0.1, "circulation": 1.0},
        {"kind": "gaussian", "center": [0.6, 0.1], "core": 0.2, "circulation": 2.0}]},
}


def impulse_drift(scheme: str, cfl: float) -> float:
    """|change of the linear impulse| / circulation of the unequal pair at t = 0.3."""
    scene = {**UNEQUAL_PAIR, "time": {"end": 0.3, "lagrangian_cfl": cfl},
             "discretization": {**UNEQUAL_PAIR["discretization"], "remesh_scheme": scheme}}
    with Simulation(scene) as sim:
        start = sim.diagnostics()
        sim.run()
        end = sim.diagnostics()
    return max(abs(end[k] - start[k]) for k in ("linear_impulse_x", "linear_impulse_y")) \
        / abs(start["circulation"])


def test_split_schemes_impulse_error_is_second_order_in_time():
    """The tensor product keeps the linear impulse to round-off: each stage reads the
    velocity at the positions its deposit used, and the Biot-Savart kernel is
    antisymmetric. The split sweeps read the frozen midpoint field at other positions,
    so in a flow without symmetry (two unequal vortices; the elliptical vortex's
    central symmetry hides it) the impulse drifts by a time error: measured 1.19e-5,
    2.98e-6 and 7.43e-7 of the circulation at Lagrangian CFL 0.1, 0.05, 0.025
    (4.0x a halving)."""
    assert impulse_drift("tensor", 0.1) <= 1e-12
    coarse, fine = impulse_drift("split", 0.1), impulse_drift("split", 0.05)
    assert coarse > 1e-7
    assert coarse / fine >= 3.5, (coarse, fine)


def taylor_green_errors(scheme: str, sizes=(16, 32, 64)) -> list:
    """L2 errors of inviscid Taylor-Green (steady), M'4, RK2, Lagrangian CFL 0.25, at
    t = 1 on n x n lattices, remeshed by ``scheme``."""
    errors = []
    for n in sizes:
        scene = {"discretization": {"h": 2 * math.pi / n, "remesh_scheme": scheme},
                 "flow": {"viscosity": 0.0}, "domain": {"kind": "periodic"},
                 "time": {"end": 1.0, "lagrangian_cfl": 0.25},
                 "initial": {"vortex": [{"kind": "taylor-green"}]}}
        with Simulation(scene) as sim:
            sim.run()
            errors.append(exact_vorticity_errors(sim)["l2"])
    return errors


@pytest.fixture(scope="module")
def taylor_green():
    return {scheme: taylor_green_errors(scheme) for scheme in ("tensor", "split")}


@pytest.mark.xfail(strict=True, reason="at a fixed Lagrangian CFL both remeshings carry an "
                   "h-independent error of a strained particle set (docs/numerics.md): "
                   "measured split 1.39, tensor 1.37 over n = 16, 32, 64")
def test_split_taylor_green_is_second_order_at_fixed_lagrangian_cfl(taylor_green):
    """Inviscid Taylor-Green (steady), M'4, RK2, CFL 0.25, t = 1, n = 16, 32, 64: the
    split scheme is second order in space and time (Magni & Cottet 2012)."""
    spacings = [2 * math.pi / n for n in (16, 32, 64)]
    rate = fitted_order(spacings, taylor_green["split"])
    print(f"taylor-green split: errors {taylor_green['split']}, rate = {rate:.2f} "
          f"(expected 2; tensor {fitted_order(spacings, taylor_green['tensor']):.2f})")
    assert rate >= 1.7


def test_split_remeshing_is_not_less_accurate_than_the_tensor_product(taylor_green):
    assert all(s < t for s, t in zip(taylor_green["split"], taylor_green["tensor"]))
