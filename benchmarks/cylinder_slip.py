"""Slip at the wall of the impulsively started cylinder against lambda and the band's width.

Each row runs the built-in ``cylinder-re550`` scene at D / h = ``--spacings`` and
Lagrangian CFL ``--cfl`` to T = ``--end`` with the row's penalization factor lambda and
mollification half-width eps / h, then reports the velocity the vorticity induces
(with the stream) on the wall r = R and at r = R - eps (the band's inner edge), as the
largest and the r.m.s. magnitude over 256 points of each circle in units of U, beside
the drag at the end (penalization estimate). The velocity is the field after the last
step's transport and diffusion, before the next penalization.

    python benchmarks/cylinder_slip.py --rows 1e4,2 1e6,2 1e8,2 1e8,1 1e8,3
    python benchmarks/cylinder_slip.py --rows 1e8,2,1 1e8,2,2 1e8,2,3 1e8,2,4

A row is ``lambda,eps/h`` or ``lambda,eps/h,iterations`` (``bodies.penalization_iterations``,
1 by default). Figures, never pass/fail. About 20 s a row at the defaults
on two idle cores.
"""

import argparse

import numpy as np

from taichi_mr import Simulation, load_scene


def slip(sim, radius: float) -> tuple:
    """(max, r.m.s.) of |u| on the circle of ``radius`` about the cylinder's centre."""
    angle = np.linspace(0, 2 * np.pi, 256, endpoint=False)
    points = radius * np.stack([np.cos(angle), np.sin(angle)], axis=1)
    speed = np.hypot(*sim.velocity_at(points).T)
    return float(speed.max()), float(np.sqrt((speed**2).mean()))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rows", nargs="+", default=["1e4,2", "1e6,2", "1e8,2", "1e8,1",
                                                      "1e8,3"])
    parser.add_argument("--spacings", type=float, default=64, help="D / h")
    parser.add_argument("--cfl", type=float, default=0.05)
    parser.add_argument("--end", type=float, default=1.0, help="final T = U t / R")
    args = parser.parse_args()
    h = 1 / args.spacings
    print(f"cylinder-re550, D/h = {args.spacings:g}, CFL {args.cfl}, T = {args.end:g}")
    print("| lambda | eps / h | iterations | max \\|u\\| at r = R | r.m.s. | "
          "max \\|u\\| at r = R - eps | r.m.s. | Cd | stepping s |")
    print("|---|---|---|---|---|---|---|---|---|")
    for row in args.rows:
        factor, width, *more = (float(x) for x in row.split(","))
        iterations = int(more[0]) if more else 1
        scene = load_scene("cylinder-re550", {
            "discretization.h": h, "time.lagrangian_cfl": args.cfl,
            "time.end": args.end / 2, "bodies.penalization": factor,
            "bodies.mollification": width, "bodies.penalization_iterations": iterations})
        with Simulation(scene) as sim:
            sim.run()
            wall = slip(sim, 0.5)
            inner = slip(sim, 0.5 - width * h)
            drag = sim.diagnostics(energy=False)["drag_coefficient"]
        print(f"| {factor:g} | {width:g} | {iterations} | {wall[0]:.4f} | {wall[1]:.4f} | "
              f"{inner[0]:.4f} | {inner[1]:.4f} | {drag:.4f} | {sim.wall_time:.1f} |",
              flush=True)


if __name__ == "__main__":
    main()
