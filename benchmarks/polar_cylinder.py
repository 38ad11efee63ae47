"""The impulsively started cylinder on a body-fitted polar level against Koumoutsakos &
Leonard (1995).

Steps :class:`~taichi_mr.multiresolution.polar_wall.PolarWallLevel` (cylinder of
diameter 1 at rest in a unit stream, log-polar particles from the wall to ``--outer``)
for each ``--rows`` entry ``radial_intervals,angles,dt`` to T = U t / R = ``--end`` and
prints the drag coefficient (from the fluid's linear impulse, -dI/dt) at the reference
times of the published curve, its distance to it, the circulation, the vorticity that
left through the outer circle, the mean Schwarz iterations and the wall time. Figures,
never pass/fail.

    python benchmarks/polar_cylinder.py --rows 64,256,0.01 128,512,0.005 --end 3
"""

import argparse
import time

import numpy as np

from taichi_mr.bodies.references import KOUMOUTSAKOS_LEONARD_RE550, relative_errors
from taichi_mr.multiresolution.polar_wall import PolarWallLevel


def run(intervals: int, angles: int, dt: float, end: float, outer: float, reynolds: float):
    """(times, drag coefficients, level, wall seconds, mean iterations) of one run."""
    level = PolarWallLevel((0.0, 0.0), 0.5, outer, (intervals + 1, angles), 1 / reynolds)
    times, drag, iterations = [], [], []
    previous = level.impulse()
    start = time.perf_counter()
    for step in range(int(round(end / (2 * dt)))):
        level.step(dt)
        impulse = level.impulse()
        times.append((step + 1) * dt)
        drag.append(-(impulse[0] - previous[0]) / dt / 0.5)
        iterations.append(level._warm.schwarz_iterations)
        previous = impulse
    seconds = time.perf_counter() - start
    return np.array(times), np.array(drag), level, seconds, float(np.mean(iterations))


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rows", nargs="+", default=["64,256,0.01", "128,512,0.005"])
    parser.add_argument("--end", type=float, default=3.0, help="final T = U t / R")
    parser.add_argument("--outer", type=float, default=2.0, help="outer radius (D = 1)")
    parser.add_argument("--reynolds", type=float, default=550.0)
    args = parser.parse_args()
    reference = KOUMOUTSAKOS_LEONARD_RE550
    print(f"Re = {args.reynolds:g}, outer radius {args.outer:g}, to T = {args.end:g}")
    print("| radii x angles | dt | wall dr | " + " | ".join(f"Cd(T={t:g})" for t in reference)
          + " | circulation | released | iterations | wall s |")
    print("|---" * (len(reference) + 7) + "|")
    for row in args.rows:
        intervals, angles, dt = row.split(",")
        times, drag, level, wall, iterations = run(int(intervals), int(angles), float(dt),
                                                   args.end, args.outer, args.reynolds)
        errors = relative_errors(times, drag, reference)
        cells = [f"{np.interp(t, 2 * times, drag):.3f} ({100 * e:+.1f}%)"
                 if np.isfinite(e) else "-" for t, e in zip(reference, errors.values())]
        dr = level.annulus.radii[1] - level.annulus.radii[0]
        print(f"| {int(intervals) + 1} x {angles} | {dt} | {dr:.4f} | " + " | ".join(cells)
              + f" | {level.circulation():.1e} | {level.released:.1e} | {iterations:.1f} "
              f"| {wall:.1f} |", flush=True)


if __name__ == "__main__":
    main()
