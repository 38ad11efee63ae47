"""Schwarz convergence rate against overlap width, and nested-level agreement.

Table 1: two Mehrstellen subdomains splitting [0, 2] x [0, 1] (h = 1/32, Dirichlet data
from psi = exp(-|x - (0.7, 0.4)|^2 / 0.1) + xy), overlap 2h..16h: fitted contraction per
iteration, multiplicative and additive, against the prediction of the slowest discrete
mode, iterations to 1e-10, and warm-started iterations to 1e-8 after the vortex moved by
1e-3. Table 2: three nested levels (h = 0.05, 0.025, 0.0125) against one uniform
free-space solve at 0.0125 of the composite vorticity, per patch solver and halo.
Table 3: what a level's lattice solve of its own particles leaves out, per remeshing
kernel: a Gaussian of core 0.5 on a lattice of h = 0.04, its free-space velocity from
the samples against that of their kernel extension sampled at h / 4 (the composite),
at distance 0.8-1.4 from the centre. Table 4 (``--amr``): the two-vortex scene of
tests/multiresolution/test_nested.py (3 levels, h = 0.04 to 0.01, two steps; M'6 and
M'4) and the scene elliptical-vortex-amr (same levels) run to t = 1, with each AMR
velocity solver and Schwarz overlap: the velocity at the finest occupied level's particles
against one free-space solve at that level's spacing of the composite vorticity, the
Schwarz iterations per solve and the wall time of the run. Table 5 (``--patches``): two
Lamb-Oseen vortices 4 and 6 apart on 2 levels (h = 0.04, 0.02; M'6, blocks of 8), level
1 as one patch per cluster of its blocks and as one rectangle around both: patches,
their nodes and those of the patches grown by the overlap (where the windowed
free-space solves run), the velocity at the finest level's particles after one step
against one free-space solve of the composite at h = 0.02, and the Schwarz seconds per
step over 4 steps. Table 6 (``--impulse``): the elliptical vortex on 2 levels from h =
0.04 (the scene of the AMR impulse tests), centred on a node and off it: the largest
change of the linear impulse, relative to |Gamma| R, over the 8 steps after the fine
level appears, per AMR velocity solver.

    python benchmarks/schwarz_rates.py
    PYTHONPATH=. python benchmarks/schwarz_rates.py --amr   # from the repository root
    PYTHONPATH=. python benchmarks/schwarz_rates.py --patches --impulse

Expected run time on 2 cores: about 10 seconds, 6 minutes more with --amr, 1-2 minutes
more with --patches and with --impulse.
"""

import sys
import time
from contextlib import contextmanager, nullcontext

import numpy as np

import taichi_mr as tm
import taichi_mr.multiresolution.nested_schwarz as nested
from taichi_mr.kernels.remeshing import get_remesh_kernel
from taichi_mr.lattice import support
from taichi_mr.velocity.freespace import FreeSpaceSolver
from taichi_mr.velocity.schwarz import (Region, composite_vorticity, geometric_rate,
                                        schwarz_solve, side_by_side, side_by_side_rate,
                                        solve_nested)

N = 33


def exact(x, y, shift=0.0):
    return np.exp(-((x - 0.7 - shift) ** 2 + (y - 0.4) ** 2) / 0.1) + x * y


def omega(x, y, shift=0.0):
    r2 = ((x - 0.7 - shift) ** 2 + (y - 0.4) ** 2) / 0.1
    return -np.exp(-r2) * (4 * r2 - 4) / 0.1


def pair_solve(overlap, mode, tol, shift=0.0, initial=None):
    union = Region(1.0 / (N - 1), (0.0, 0.0), (2 * N - 1, N))
    X, Y = np.meshgrid(union.x, union.y, indexing="ij")
    subdomains = side_by_side(union, omega(X, Y, shift), N - 1, overlap)
    result = schwarz_solve(subdomains, lambda x, y: exact(x, y, shift), mode=mode, tol=tol,
                           max_iterations=500, initial=initial)
    return union, result


def rate_table():
    print("overlap  rho mult (pred)     rho add (pred)      iters to 1e-10 mult/add  "
          "warm iters to 1e-8 (cold)")
    for overlap in (2, 4, 8, 16):
        union, mult = pair_solve(overlap, "multiplicative", 1e-10)
        _, add = pair_solve(overlap, "additive", 1e-10)
        predicted = side_by_side_rate(union, N - 1, overlap)
        _, previous = pair_solve(overlap, "multiplicative", 1e-8)
        _, cold = pair_solve(overlap, "multiplicative", 1e-8, shift=1e-3)
        _, warm = pair_solve(overlap, "multiplicative", 1e-8, shift=1e-3, initial=previous)
        print(f"{overlap:4d} h   {geometric_rate(mult.residuals, 5):.4f} ({predicted:.4f})    "
              f"{geometric_rate(add.residuals, 5):.4f} ({np.sqrt(predicted):.4f})    "
              f"{mult.schwarz_iterations:5d} / {add.schwarz_iterations:<5d}              "
              f"{warm.schwarz_iterations:3d} ({cold.schwarz_iterations})")


VORTICES = [(1.0, 0.0, 0.0, 0.4), (0.8, 0.1, -0.05, 0.1), (-0.5, -0.6, 0.5, 0.15)]
BOXES = [(-2.5, 2.5), (-1.25, 1.25), (-0.5, 0.5)]


def nested_levels():
    levels = []
    for n, (lo, hi) in enumerate(BOXES):
        h = 0.05 / 2**n
        x = lo + h * np.arange(int(round((hi - lo) / h)) + 1)
        X, Y = np.meshgrid(x, x, indexing="ij")
        levels.append((h, (lo, lo), sum(p * np.exp(-((X - cx) ** 2 + (Y - cy) ** 2) / s**2)
                                        for p, cx, cy, s in VORTICES)))
    return levels


def nested_table():
    levels = nested_levels()
    uniform, composite = composite_vorticity(levels, 0.0125)
    solver = FreeSpaceSolver(uniform.h)
    work = solver.workspace(*uniform.shape)
    work[...] = composite
    u, v = solver.velocity(work, *uniform.shape)
    inner = slice(160, 241)
    ur, vr = u[inner, inner], v[inner, inner]
    scale = max(np.abs(ur).max(), np.abs(vr).max())
    print("\npatch solver   halo   finest max |du| / max |u|")
    for patch_solver, halos in (("five-point", [0]), ("mehrstellen", [0]),
                                ("split", [8, 16, 24, 32, 40, 48])):
        for halo in halos:
            velocities, _ = solve_nested(levels, patch_solver=patch_solver, halo=halo)
            uf, vf = velocities[-1]
            error = max(np.abs(uf - ur).max(), np.abs(vf - vr).max()) / scale
            print(f"{patch_solver:12s} {halo:5d}   {error:.2e}")


def representation_table():
    h, ratio = 0.04, 4
    x = -4.0 + h * np.arange(201)
    X, Y = np.meshgrid(x, x, indexing="ij")
    samples = np.exp(-((X + 0.5) ** 2 + Y**2) / 0.25)
    fine = -4.0 + h / ratio * np.arange(200 * ratio + 1)
    ii = np.nonzero((x >= 0.3) & (x <= 0.9))[0]
    jj = np.nonzero((x >= -0.2) & (x <= 0.4))[0]

    def velocity(spacing, w):
        solver = FreeSpaceSolver(spacing)
        work = solver.workspace(*w.shape)
        work[...] = w
        return [a[:w.shape[0], :w.shape[1]] for a in solver.velocity(work, *w.shape)]

    coarse = velocity(h, samples)
    print("\nkernel   lattice solve against the solve of the kernel extension "
          "(max |du| / max |u|)")
    for name in ("mp4", "lambda22", "mp6"):
        weights = get_remesh_kernel(name).weight_numpy((fine[:, None] - x[None, :]) / h)
        extended = velocity(h / ratio, weights @ samples @ weights.T)
        error = max(np.abs(c[np.ix_(ii, jj)] - e[np.ix_(ii * ratio, jj * ratio)]).max()
                    for c, e in zip(coarse, extended)) / np.abs(extended[0]).max()
        print(f"{name:8s} {error:.2e}")


def finest_velocity_error(sim) -> float:
    """Max |u - u_uniform| / max |u_uniform| at the particles of the finest level holding
    any, u_uniform from one free-space solve at that level's spacing of the composite
    vorticity."""
    hierarchy = sim.model.hierarchy
    l = max(k for k, level in enumerate(hierarchy.levels)
            if support.active_node_bounds(level) is not None)
    level = hierarchy.levels[l]
    b0, c0, nx, ny = hierarchy.block_box(l, margin_blocks=2 + sim.model.kernel.support * 2**l
                                         // level.block)
    w = hierarchy.composite(l, (b0, c0, nx, ny))
    solver = FreeSpaceSolver(level.h)
    work = solver.workspace(nx, ny)
    work[...] = w
    u, v = solver.velocity(work, nx, ny)
    i0, j0, i1, j1 = support.active_node_bounds(level)
    ii, jj = np.nonzero(support.read_dense(level, i0, j0, i1 - i0, j1 - j0))
    ii, jj = ii + i0, jj + j0
    want = np.stack([u[ii - b0, jj - c0], v[ii - b0, jj - c0]], axis=1)
    got = sim.velocity_at(np.stack(level.node_positions(ii, jj), axis=1))
    return float(np.abs(got - want).max() / np.abs(want).max())


def amr_cases():
    """(name, scene builder of a dotted-key overrides dict) of table 4."""
    # the tests' scene: importable with the repository root on the path
    from tests.multiresolution.test_nested import scene as two_vortices
    two = {"time.end": 0.02}
    return [("two vortices, M'6, 2 steps",
             lambda o: two_vortices(**two, **o, **{"discretization.remesh_kernel": "mp6"})),
            ("two vortices, M'4, 2 steps", lambda o: two_vortices(**two, **o)),
            ("elliptical-vortex-amr, t = 1",
             lambda o: tm.load_scene("elliptical-vortex-amr", {"time.end": 1.0, **o}))]


def amr_table():
    print("\nfinest-level velocity against the uniform solve\n"
          f"{'case':30s} solver   overlap  error     iterations/solve  wall s  "
          "particles per level")
    for name, build in amr_cases():
        for solver, overlap in (("auto", None), ("schwarz", 24), ("schwarz", 48)):
            overrides = {"velocity.solver": solver}
            if overlap is not None:
                overrides["velocity.schwarz_overlap"] = overlap
            with tm.Simulation(build(overrides)) as sim:
                started = time.perf_counter()
                sim.run()
                seconds = time.perf_counter() - started
                iterations = sim.diagnostics().get("schwarz_iterations_mean")
                print(f"{name:30s} {solver:8s} {overlap or '-':>7}  "
                      f"{finest_velocity_error(sim):.2e}  "
                      f"{'-' if iterations is None else format(iterations, '.2f'):>10s}"
                      f"        {seconds:6.1f}  {sim.model.level_particles()}", flush=True)


@contextmanager
def one_rectangle_per_level():
    """Every level's Schwarz patches merged into one rectangle (the layout before
    disjoint patches)."""
    disjoint = nested.disjoint_boxes
    nested.disjoint_boxes = lambda rects, gap, rounded: disjoint(rects, None, rounded)
    try:
        yield
    finally:
        nested.disjoint_boxes = disjoint


def two_vortices_apart(distance: float):
    """The scene of table 5: two Lamb-Oseen vortices ``distance`` apart, 2 levels."""
    from tests.multiresolution.test_nested import scene
    half = distance / 2
    return scene(**{"velocity.solver": "schwarz", "discretization.remesh_kernel": "mp6",
                    "discretization.block": 8, "multiresolution.levels": 2,
                    "domain.capacity": 384, "time.end": 10.0, "initial.vortex": [
                        {"kind": "lamb-oseen", "center": [-half, 0.1], "circulation": 1.0,
                         "core": 0.12},
                        {"kind": "lamb-oseen", "center": [half, -0.1], "circulation": -0.7,
                         "core": 0.15}]})


def patches_table(steps: int = 4):
    print("\nlevel 1 of two vortices apart: disjoint patches and one rectangle\n"
          "distance  layout     patches  nodes   grown nodes  error after 1 step  "
          "Schwarz s/step")
    for distance in (4.0, 6.0):
        for layout in ("disjoint", "one rectangle"):
            with one_rectangle_per_level() if layout == "one rectangle" else nullcontext():
                with tm.Simulation(two_vortices_apart(distance)) as sim:
                    sim.step()
                    error = finest_velocity_error(sim)
                    before = sim.timers.seconds["schwarz"]
                    for _ in range(steps):
                        sim.step()
                    seconds = (sim.timers.seconds["schwarz"] - before) / steps
                    boxes = sim.model.velocity.geometry()[1][1]
                    halo = sim.model.schwarz["halo"]
            nodes = sum(nx * ny for _, _, nx, ny in boxes)
            grown = sum((nx + 2 * halo) * (ny + 2 * halo) for _, _, nx, ny in boxes)
            print(f"{distance:6.1f}    {layout:13s} {len(boxes):3d}  {nodes:7d}  {grown:9d}"
                  f"      {error:.2e}           {seconds:.3f}", flush=True)


def impulse_drift(solver: str, center) -> float:
    """Largest change of the linear impulse / (|Gamma| R) over the 8 steps after the
    fine level appears (elliptical vortex, 2 levels from h = 0.04)."""
    from tests.multiresolution.test_nested import booked
    overrides = {"discretization.h": 0.04, "multiresolution.levels": 2,
                 "discretization.block": 8, "multiresolution.refine_tolerance": 5e-3,
                 "time.lagrangian_cfl": 0.25, "domain.capacity": 256, "time.end": 1.0,
                 "velocity.solver": solver, "initial.vortex.0.center": list(center)}
    with tm.Simulation(tm.load_scene("elliptical-vortex-amr", overrides)) as sim:
        d0 = sim.diagnostics()
        start = booked(sim, d0)
        while sim.model.level_particles()[1] == 0:
            sim.step()
        drift = 0.0
        for _ in range(8):
            sim.step()
            drift = max(drift, np.abs(booked(sim, sim.diagnostics()) - start)[1:3].max())
    return drift / (abs(d0["circulation"]) * np.sqrt(d0["angular_impulse"] / d0["circulation"]))


def impulse_table():
    print("\nlinear impulse change over the 8 steps after a level appears, / (|Gamma| R)\n"
          "centre              auto      schwarz")
    for center in ((0.0, 0.0), (0.0137, 0.0291)):
        print(f"{str(center):18s}  {impulse_drift('auto', center):.2e}  "
              f"{impulse_drift('schwarz', center):.2e}", flush=True)


if __name__ == "__main__":
    rate_table()
    nested_table()
    representation_table()
    if "--amr" in sys.argv[1:]:
        amr_table()
    if "--patches" in sys.argv[1:]:
        patches_table()
    if "--impulse" in sys.argv[1:]:
        impulse_table()
