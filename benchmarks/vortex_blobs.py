"""The vortex-blob method with FMM velocity (no remeshing) against the remeshed
method on the elliptical vortex: error against run time, in the same run.

Both methods start from the same particles (the nodes of a uniform lattice of spacing
h holding the MMZ elliptical vortex, circulations omega h^2) and take the same number
of RK2 steps to ``--end`` (the remeshed run's, Lagrangian CFL ``--cfl``, M'6). The
blob method moves Gaussian blobs of core delta = ``--overlap`` h (zeta = exp(-r^2 /
delta^2) / (pi delta^2)) with their own velocity, by the FMM of
:func:`taichi_mr.velocity.fmm.blob_velocity` at relative accuracy ``--accuracy``, and
never remeshes. Its vorticity at the end is the blob sum at the reference's points
(SciPy's k-d tree lists the blobs within 6 delta). Errors are against a remeshed
uniform reference at ``--reference-h`` (half the CFL), at every other node, relative
to its max |omega|, max norm and L2, as in ``benchmarks/elliptical_work_precision.py``.
The time is the stepping's wall time (compilation and the error evaluation excluded).

    python benchmarks/vortex_blobs.py [--h 0.04,0.03,0.02] [--end 1.5] [--overlap 1.5]

About 3 minutes on two cores with the defaults. The last lines give, for each
remeshed run's error, the time the blob method needs to reach it (interpolated
log-log along the blob curve), where its curve reaches that error at all.
"""

import argparse
import time

import numpy as np
from scipy.spatial import cKDTree

import taichi_mr as tm
from amr_elliptical import reference_samples, run
from taichi_mr.velocity.fmm import blob_velocity

COMMON = {"discretization.remesh_kernel": "mp6"}
CUTOFF = 6.0          # blobs within CUTOFF delta of a point: exp(-36) of the peak


def blob_vorticity(points, positions, circulations, core: float) -> np.ndarray:
    """sum_q Gamma_q exp(-|x - x_q|^2 / delta^2) / (pi delta^2) at ``points``."""
    near = cKDTree(points).sparse_distance_matrix(cKDTree(positions), CUTOFF * core,
                                                  output_type="coo_matrix")
    weights = np.exp(-(near.data / core) ** 2) / (np.pi * core**2) * circulations[near.col]
    return np.bincount(near.row, weights=weights, minlength=len(points))


def blob_run(positions, circulations, core: float, dt: float, steps: int,
             accuracy: float):
    """(positions at the end, wall seconds) of ``steps`` Heun steps of the blobs."""
    x = positions.copy()
    started = time.perf_counter()
    for _ in range(steps):
        u0 = blob_velocity(x, circulations, core, method="fmm", accuracy=accuracy)
        u1 = blob_velocity(x + dt * u0, circulations, core, method="fmm",
                           accuracy=accuracy)
        x += 0.5 * dt * (u0 + u1)
    return x, time.perf_counter() - started


def errors(got, wanted) -> tuple:
    scale = np.abs(wanted).max()
    return (float(np.abs(got - wanted).max() / scale),
            float(np.sqrt(((got - wanted) ** 2).sum() / (wanted**2).sum())))


def time_to_reach(error: float, curve: list) -> float | None:
    """Seconds at which the (seconds, error) curve, interpolated log-log between its
    points in order of decreasing error, reaches ``error``; None outside it."""
    for (t0, e0), (t1, e1) in zip(curve, curve[1:]):
        if e1 <= error <= e0 and e0 > e1:
            f = np.log(e0 / error) / np.log(e0 / e1)
            return float(np.exp(np.log(t0) + f * np.log(t1 / t0)))
    return None


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    floats = lambda text: [float(v) for v in text.split(",") if v]  # noqa: E731
    parser.add_argument("--h", type=floats, default=floats("0.04,0.03,0.02"))
    parser.add_argument("--reference-h", type=float, default=0.01)
    parser.add_argument("--cfl", type=float, default=0.1)
    parser.add_argument("--end", type=float, default=1.5)
    parser.add_argument("--overlap", type=float, default=1.5, help="blob core / h")
    parser.add_argument("--accuracy", type=float, default=1e-6,
                        help="relative accuracy of the FMM and of the blob correction")
    args = parser.parse_args()
    common = {**COMMON, "time.lagrangian_cfl": args.cfl}
    points, wanted, ref_seconds = reference_samples(common, args.reference_h,
                                                    args.cfl / 2, args.end)
    print(f"elliptical vortex to t = {args.end:g}, CFL {args.cfl:g}; reference h = "
          f"{args.reference_h:g} ({ref_seconds:.0f} s); blobs: core {args.overlap:g} h, "
          f"FMM accuracy {args.accuracy:g}")
    print(f"{'run':26s} {'wall s':>7s} {'steps':>5s} {'particles':>9s} {'max err':>9s} "
          f"{'L2 err':>9s}", flush=True)
    curves = {"remeshed": [], "blobs": []}
    for h in sorted(args.h, reverse=True):
        sim, seconds = run({**common, "discretization.h": h}, args.end)
        steps = sim.step_count
        remeshed = errors(sim.vorticity_at(points), wanted)
        particles = sim.particle_steps / max(steps, 1)
        sim.close()
        start = tm.Simulation(tm.load_scene("elliptical-vortex", {**common,
                                                                  "discretization.h": h}))
        positions, circulations = start.model.particles()
        start.close()
        blob_velocity(positions[:64], circulations[:64], args.overlap * h)   # compile
        end, blob_seconds = blob_run(positions, circulations, args.overlap * h,
                                     args.end / steps, steps, args.accuracy)
        blob = errors(blob_vorticity(points, end, circulations, args.overlap * h), wanted)
        curves["remeshed"].append((seconds, remeshed[0]))
        curves["blobs"].append((blob_seconds, blob[0]))
        for label, wall, count, (emax, el2) in (
                (f"remeshed h = {h:g}", seconds, particles, remeshed),
                (f"blobs h = {h:g}", blob_seconds, len(circulations), blob)):
            print(f"{label:26s} {wall:7.1f} {steps:5d} {count:9.0f} {emax:9.3e} {el2:9.3e}",
                  flush=True)
    print("\ntime to reach each remeshed run's max error:")
    for seconds, error in curves["remeshed"]:
        blobs = time_to_reach(error, curves["blobs"])
        reached = (f"blobs {blobs:.1f} s ({blobs / seconds:.1f}x)" if blobs is not None
                   else "blobs: not reached on their curve")
        print(f"  {error:.3e}: remeshed {seconds:.1f} s, {reached}")


if __name__ == "__main__":
    main()
