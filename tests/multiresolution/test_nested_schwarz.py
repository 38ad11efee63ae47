"""Nested levels with the Schwarz velocity solver: exact inside the finest level,
iterations reported, bad overlaps refused."""

import numpy as np
import pytest

import taichi_mr as tm
from taichi_mr.kernels.remeshing import get_remesh_kernel
from taichi_mr.lattice import support
from taichi_mr.velocity.freespace import FreeSpaceSolver

from .test_nested import scene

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
    level = sim.hierarchy.levels[-1]
    i0, j0, i1, j1 = support.active_node_bounds(level)
    ii, jj = np.nonzero(support.read_dense(level, i0, j0, i1 - i0, j1 - j0))
    return np.stack(level.node_positions(ii + i0, jj + j0), axis=1)


def uniform_velocity(sim, points) -> np.ndarray:
    """Velocity at the finest level's nodes ``points`` of one free-space solve, at the
    finest spacing, of the simulation's composite vorticity."""
    x, y, w = sim.composite()
    solver = FreeSpaceSolver(sim.hierarchy.levels[-1].h)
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
        assert sim.diagnostics()["schwarz_iterations"] == len(sim.hierarchy) + 1
        got = sim.velocity_at(points)
        want = uniform_velocity(sim, points)
    assert np.abs(got - want).max() / np.abs(want).max() < 1e-6


def test_an_overlap_within_the_kernel_support_is_refused_before_any_work():
    kernel = get_remesh_kernel(scene().get("discretization.remesh_kernel"))
    with pytest.raises(tm.SceneError, match="schwarz_overlap .* must be wider than the support"):
        tm.Simulation(scene(**{"velocity.solver": "schwarz",
                               "velocity.schwarz_overlap": kernel.support}))


def test_a_resumed_run_continues_where_it_stopped(tmp_path):
    """To round-off: the deposits' atomic additions sum in no fixed order."""
    with tm.Simulation(scene(**{**SCHWARZ, "time.end": 0.01})) as sim:
        sim.run()
        path = sim.save_checkpoint(tmp_path / "checkpoint.h5")
        with tm.Simulation.from_checkpoint(path) as resumed:
            assert resumed.schwarz_solves == sim.schwarz_solves > 0
            resumed.step()
            sim.step()
            got, want = resumed.composite()[2], sim.composite()[2]
            assert np.abs(got - want).max() <= 1e-12 * np.abs(want).max()
            assert resumed.diagnostics()["schwarz_iterations_mean"] == pytest.approx(2.0)
