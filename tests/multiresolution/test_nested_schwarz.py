"""Nested levels with the Schwarz velocity solver: exact inside the finest level, also
where a level is several disjoint patches; iterations reported, bad overlaps refused;
circulation kept and the linear impulse nearly so when a level appears."""

import numpy as np
import pytest

import taichi_mr as tm
from taichi_mr.kernels.remeshing import get_remesh_kernel
from taichi_mr.lattice import support
from taichi_mr.multiresolution.nested_velocity import rounded_box
from taichi_mr.velocity.freespace import FreeSpaceSolver

from .test_nested import booked, scene

# M'6: a level's lattice solve of its own particles then differs from their kernel
# extension (the composite) by O((k h)^6), far below the tolerance; M'4's O((k h)^4)
# reaches 5e-7 here (docs/schwarz.md)
SCHWARZ = {"velocity.solver": "schwarz", "time.end": 0.02,
           "discretization.remesh_kernel": "mp6"}


@pytest.fixture(scope="module")
def nested():
    sim = tm.Simulation(scene(**SCHWARZ))
    sim.run()
    yield sim
    sim.close()


def finest_particles(sim) -> np.ndarray:
    """(n, 2) positions of the finest level's nonzero particles."""
    level = sim.model.hierarchy.levels[-1]
    i0, j0, i1, j1 = support.active_node_bounds(level)
    ii, jj = np.nonzero(support.read_dense(level, i0, j0, i1 - i0, j1 - j0))
    return np.stack(level.node_positions(ii + i0, jj + j0), axis=1)


def uniform_velocity(sim, points) -> np.ndarray:
    """Velocity at the finest level's nodes ``points`` of one free-space solve, at the
    finest spacing, of the simulation's composite vorticity."""
    x, y, w = sim.model.composite()
    solver = FreeSpaceSolver(sim.model.hierarchy.levels[-1].h)
    work = solver.workspace(*w.shape)
    work[...] = w
    u, v = solver.velocity(work, *w.shape)
    i, j = np.rint((points - [x[0, 0], y[0, 0]]) / solver.h).astype(int).T
    return np.stack([u[i, j], v[i, j]], axis=1)


def test_velocity_inside_the_finest_level_matches_a_uniform_fine_solve(nested):
    points = finest_particles(nested)
    want = uniform_velocity(nested, points)
    error = np.abs(nested.velocity_at(points) - want).max() / np.abs(want).max()
    assert error < 1e-6, error


def test_iterations_and_residual_are_reported(nested):
    d = nested.diagnostics()
    tolerance = nested.scene.get("velocity.schwarz_tolerance")
    # levels take data from their parent only: one sweep solves, the second confirms
    assert d["schwarz_iterations"] == 2, d["schwarz_iterations"]
    assert 0 <= d["schwarz_residual"] <= tolerance
    assert d["schwarz_iterations_mean"] == pytest.approx(2.0)


def test_additive_variant_gives_the_same_velocity_in_more_iterations(nested):
    points = finest_particles(nested)
    with tm.Simulation(scene(**{**SCHWARZ, "velocity.schwarz_variant": "additive"})) as sim:
        sim.run()
        assert sim.diagnostics()["schwarz_iterations"] == len(sim.model.hierarchy) + 1
        got = sim.velocity_at(points)
        want = uniform_velocity(sim, points)
    assert np.abs(got - want).max() / np.abs(want).max() < 1e-6


def test_an_overlap_within_the_kernel_support_is_refused_before_any_work():
    kernel = get_remesh_kernel(scene().get("discretization.remesh_kernel"))
    with pytest.raises(tm.SceneError, match="schwarz_overlap .* must be wider than the support"):
        tm.Simulation(scene(**{"velocity.solver": "schwarz",
                               "velocity.schwarz_overlap": kernel.support}))


def test_a_resumed_run_continues_where_it_stopped(tmp_path):
    """Bit for bit: on the CPU every deposit sums in a fixed order (tile colours, no
    atomics)."""
    with tm.Simulation(scene(**{**SCHWARZ, "time.end": 0.01})) as sim:
        sim.run()
        path = sim.save_checkpoint(tmp_path / "checkpoint.h5")
        with tm.Simulation.from_checkpoint(path) as resumed:
            assert resumed.model.velocity.solves == sim.model.velocity.solves > 0
            resumed.step()
            sim.step()
            got, want = resumed.model.composite()[2], sim.model.composite()[2]
            assert np.array_equal(got, want)
            assert resumed.diagnostics()["schwarz_iterations_mean"] == pytest.approx(2.0)


def test_two_vortices_far_apart_make_two_patches_that_agree_with_a_uniform_fine_solve():
    """Two Lamb-Oseen vortices 4 apart on 2 levels: level 1 is two patches, one around
    each, 80% of the nodes of the one rectangle around both; the velocity at the
    finest level's particles is that of one free-space solve at the finest spacing of
    the same composite vorticity (4.4e-7 of max |u|)."""
    overrides = {**SCHWARZ, "discretization.block": 8, "multiresolution.levels": 2,
                 "initial.vortex": [
                     {"kind": "lamb-oseen", "center": [-2.0, 0.1], "circulation": 1.0,
                      "core": 0.12},
                     {"kind": "lamb-oseen", "center": [2.0, -0.1], "circulation": -0.7,
                      "core": 0.15}]}
    with tm.Simulation(scene(**overrides)) as sim:
        sim.run()
        patches = sim.model.velocity.geometry().boxes[1]
        b, reach = sim.model.hierarchy.bounds(1, first=1), sim.model.velocity.margins[1]
        single = rounded_box(b[0] - reach, b[1] - reach, b[2] + reach, b[3] + reach,
                              nodes=True)
        points = finest_particles(sim)
        want = uniform_velocity(sim, points)
        error = np.abs(sim.velocity_at(points) - want).max() / np.abs(want).max()
    area = sum(nx * ny for _, _, nx, ny in patches)
    print(f"level 1: {len(patches)} patches of {area} nodes (one rectangle: "
          f"{single[2] * single[3]}); velocity against the uniform solve {error:.2g}")
    assert len(patches) == 2, patches
    assert area < single[2] * single[3]
    assert error < 1e-6, error


def test_a_level_appears_with_circulation_kept_and_the_impulse_nearly():
    """The elliptical vortex (off the lattice's symmetry centre) on two levels from
    h = 0.04: the fine level appears at step 12. Circulation is kept to round-off. A
    particle reads the finest patch holding its deposit with that deposit's weights,
    but the Schwarz velocity is not pairwise antisymmetric (docs/schwarz.md): the
    linear impulse changes by 1.0e-9 of |Gamma| R over the 8 steps after (5.6e-9 when
    coarser particles read finer patches with the finer kernel)."""
    overrides = {"discretization.h": 0.04, "multiresolution.levels": 2,
                 "discretization.block": 8, "multiresolution.refine_tolerance": 5e-3,
                 "time.lagrangian_cfl": 0.25, "domain.capacity": 256, "time.end": 1.0,
                 "velocity.solver": "schwarz", "initial.vortex.0.center": [0.0137, 0.0291]}
    with tm.Simulation(tm.load_scene("elliptical-vortex-amr", overrides)) as sim:
        d0 = sim.diagnostics()
        start = booked(sim, d0)
        while sim.model.level_particles()[1] == 0 and sim.step_count < 40:
            sim.step()
        appeared = sim.step_count
        drift = []
        for _ in range(8):
            sim.step()
            drift.append(np.abs(booked(sim, sim.diagnostics()) - start))
    gamma0 = d0["circulation"]
    radius = np.sqrt(d0["angular_impulse"] / gamma0)
    drift = np.array(drift) / (abs(gamma0) * np.array([1, radius, radius, radius**2]))
    assert 1 < appeared < 40, appeared
    assert drift[:, 0].max() <= 1e-12, drift[:, 0]
    assert drift[:, 1:3].max() <= 2.5e-9, drift[:, 1:3]
