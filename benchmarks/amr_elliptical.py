"""Nested levels against one uniform level on the elliptical vortex: error, particles,
wall time.

Runs the elliptical vortex to ``--end`` three ways: a reference (uniform, half the
finest spacing, M'6, half the Lagrangian CFL, the ``--scheme`` of remeshing), the uniform run at the finest AMR
spacing, and the AMR hierarchy at each refine tolerance given. Errors are the
vorticity at the reference's nodes (every other node) against the reference,
relative to its max |omega|, in the max norm and in L2. Every configuration first
runs a few steps to compile its kernels (a hierarchy with all its levels), so the wall
times are of the stepping.

    python benchmarks/amr_elliptical.py --end 1.5 --tolerances 1e-3,2e-3
    python benchmarks/amr_elliptical.py --end 1.5 --tolerances 1e-3 --scheme split
    python benchmarks/amr_elliptical.py --h 0.02 --levels 2 --block 8 --tolerances 5e-3
    python benchmarks/amr_elliptical.py --h 0.02 --levels 2 --block 8 --end 0.5 \
        --tolerances 5e-3 --solver auto,schwarz

take 7-10 minutes each on 2 cores (about half of it the reference). ``--solver`` names
the AMR velocity solvers to run (``velocity.solver``: auto, schwarz); a Schwarz run
also reports its mean iterations per velocity solve.
"""

import argparse
import time

import numpy as np

import taichi_mr as tm


def run(overrides: dict, end: float):
    """(simulation, wall seconds) of the elliptical vortex run to ``end``, after short
    runs of the same scene that compile the kernels (for a hierarchy, one as given and
    one refined everywhere, so that the levels the run starts on and the finest one
    have their kernels compiled before the timed run)."""
    if overrides.get("multiresolution.mode", "uniform") in ("uniform", "amr"):
        # like with like: the tensor-product remeshing of the mapped levels on the
        # lattice levels too (the scene's own is the split scheme)
        overrides = {"discretization.remesh_scheme": "tensor", **overrides}
    warms = [{**overrides, "time.end": 0.02}]
    if overrides.get("multiresolution.mode") == "amr":
        warms.append({**warms[0], "multiresolution.refine_tolerance": 1e-12,
                      "multiresolution.coarsen_tolerance": 1e-13})
    for warm in warms:
        warm = tm.Simulation(tm.load_scene("elliptical-vortex", warm))
        warm.run()
        warm.close()
    sim = tm.Simulation(tm.load_scene("elliptical-vortex", {**overrides, "time.end": end}))
    started = time.perf_counter()
    sim.run()
    return sim, time.perf_counter() - started


def reference_samples(common: dict, h: float, cfl: float, end: float):
    """(points, vorticity, wall seconds) of a uniform reference at spacing ``h`` and
    Lagrangian CFL ``cfl`` run to ``end``: its vorticity at every other node."""
    ref, seconds = run({**common, "discretization.h": h, "time.lagrangian_cfl": cfl,
                        "domain.capacity": 2048}, end)
    x, y, w = ref.model.lattice_vorticity()
    points = np.stack([x[::2, ::2].ravel(), y[::2, ::2].ravel()], axis=1)
    wanted = w[::2, ::2].ravel()
    ref.close()
    return points, wanted, seconds


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--h", type=float, default=0.04, help="level-0 spacing")
    parser.add_argument("--levels", type=int, default=3)
    parser.add_argument("--tolerances", default="1e-3,2e-3")
    parser.add_argument("--buffer", type=int, default=2)
    parser.add_argument("--block", type=int, default=16, help="nodes per side of a block")
    parser.add_argument("--end", type=float, default=1.5)
    parser.add_argument("--cfl", type=float, default=0.1)
    parser.add_argument("--kernel", default="mp6")
    parser.add_argument("--scheme", default="tensor", choices=("tensor", "split"),
                        help="remeshing of every run, the reference's included")
    parser.add_argument("--solver", default="auto", help="AMR velocity solvers, comma-separated")
    args = parser.parse_args()
    finest = args.h / 2 ** (args.levels - 1)
    common = {"discretization.remesh_kernel": args.kernel, "time.lagrangian_cfl": args.cfl,
              "discretization.remesh_scheme": args.scheme}
    capacity = 512 * 2 ** (args.levels - 1)
    ref, _ = run({**common, "discretization.h": finest / 2, "domain.capacity": 2 * capacity,
                  "discretization.remesh_kernel": "mp6",
                  "time.lagrangian_cfl": args.cfl / 2}, args.end)
    x, y, w = ref.model.lattice_vorticity()
    points = np.stack([x[::2, ::2].ravel(), y[::2, ::2].ravel()], axis=1)
    wanted = w[::2, ::2].ravel()
    ref.close()
    print(f"elliptical vortex to t = {args.end:g}: {args.kernel}, {args.scheme} remeshing, "
          f"Lagrangian CFL {args.cfl:g};"
          f" reference h = {finest / 2:g}")
    print(f"{'run':46s} {'wall s':>7s} {'steps':>5s} {'mean particles':>14s} "
          f"{'max err':>9s} {'L2 err':>9s} {'lambda':>7s} {'schwarz it':>10s}")

    def report(name, sim, seconds):
        got = sim.vorticity_at(points)
        e_max = np.abs(got - wanted).max() / np.abs(wanted).max()
        e_l2 = np.sqrt(((got - wanted) ** 2).sum() / (wanted**2).sum())
        d = sim.diagnostics()
        mean = sim.particle_steps / max(sim.step_count, 1)
        iterations = d.get("schwarz_iterations_mean")
        print(f"{name:46s} {seconds:7.1f} {sim.step_count:5d} {mean:14.0f} {e_max:9.3e} "
              f"{e_l2:9.3e} {d['aspect_ratio']:7.4f} "
              f"{'-' if iterations is None else format(iterations, '.2f'):>10s}", flush=True)
        print("    stage seconds: " + ", ".join(f"{stage} {spent:.1f}" for stage, spent
                                              in sim.timers.as_dict().items()))
        sim.close()
        return got

    uniform, seconds = run({**common, "discretization.h": finest, "domain.capacity": capacity},
                           args.end)
    uniform_values = report(f"uniform h = {finest:g}", uniform, seconds)
    for tolerance in (float(t) for t in args.tolerances.split(",")):
        first = None
        for solver in args.solver.split(","):
            amr, seconds = run({**common, "multiresolution.mode": "amr",
                                "discretization.h": args.h, "velocity.solver": solver,
                                "multiresolution.levels": args.levels, "domain.capacity": 512,
                                "multiresolution.refine_tolerance": tolerance,
                                "multiresolution.coarsen_tolerance": tolerance / 4,
                                "multiresolution.buffer": args.buffer,
                                "discretization.block": args.block}, args.end)
            got = report(f"amr {args.levels} levels, tol {tolerance:g}, block {args.block}, "
                         f"{solver}", amr, seconds)
            scale = np.abs(wanted).max()
            against = np.abs(got - uniform_values).max() / scale
            line = f"    {solver} against the uniform run: {against:.3e}"
            if first is None:
                first = (solver, got)
            else:
                line += (f", against amr {first[0]}: "
                         f"{np.abs(got - first[1]).max() / scale:.3e}")
            print(line + " (max |omega| difference, relative)", flush=True)


if __name__ == "__main__":
    main()
