"""Galilean check: the cylinder towed through fluid at rest against the fixed one in a stream.

Each row runs the built-in ``cylinder-re550`` scene at D / h and Lagrangian CFL of the
row twice to T = ``--end``: as it is (the cylinder fixed in a unit stream) and towed at
velocity (-1, 0) through fluid at rest, the same flow in the body's frame. It reports
the penalization's drag of both at T = 1, 2, ... averaged over the time the body takes
to cross one spacing, h / U (the lattice's sampling of a moving body's band repeats
with it), their relative difference, and the towed drag's spread (max - min) over that
window.

    python benchmarks/cylinder_galilean.py --rows 32,0.1 64,0.05 128,0.025

A row is ``D/h,cfl``; ``--penalization`` sets lambda, ``--kernel`` the remeshing
kernel, ``--scheme`` the remeshing scheme (tensor or split). Figures, never pass/fail.
About 3 minutes for the D/128 row on two idle cores.
"""

import argparse

import numpy as np

from taichi_mr import Simulation, load_scene
from taichi_mr.bodies.references import window_mean
from taichi_mr.simulation import Callback

TOWED = {"flow.free_stream": [0.0, 0.0], "body.0.velocity": [-1.0, 0.0]}


def history(overrides: dict):
    """(t, drag) of every step of one run."""
    rows = []
    with Simulation(load_scene("cylinder-re550", overrides)) as sim:
        sim.run(callbacks=[Callback(lambda s: rows.append(s.diagnostics(energy=False)))])
    return (np.array([r["time"] for r in rows]),
            np.array([r["drag_coefficient"] for r in rows]))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rows", nargs="+", default=["32,0.1", "64,0.05"])
    parser.add_argument("--end", type=float, default=2.0, help="final T = U t / R")
    parser.add_argument("--penalization", type=float, default=1e8)
    parser.add_argument("--kernel", default="mp4", help="discretization.remesh_kernel")
    parser.add_argument("--scheme", default="tensor", choices=("tensor", "split"),
                        help="discretization.remesh_scheme")
    args = parser.parse_args()
    times = [float(T) for T in range(1, int(args.end) + 1)]
    print(f"remeshing kernel {args.kernel}, {args.scheme} remeshing, "
          f"lambda = {args.penalization:g}")
    print("| D/h, CFL | T | fixed | towed | difference | towed spread |")
    print("|---|---|---|---|---|---|")
    for row in args.rows:
        spacings, cfl = (float(x) for x in row.split(","))
        h = 1 / spacings
        base = {"discretization.h": h, "time.lagrangian_cfl": cfl, "time.end": args.end / 2,
                "output.diagnostics_every": 1, "bodies.penalization": args.penalization,
                "discretization.remesh_kernel": args.kernel,
                "discretization.remesh_scheme": args.scheme}
        fixed, towed = history(base), history({**base, **TOWED})
        for T in times:
            a = window_mean(*fixed, T / 2, h)
            b = window_mean(*towed, T / 2, h)
            t, cd = towed
            kept = (t >= T / 2 - h) & (t <= T / 2)
            print(f"| {spacings:g}, {cfl:g} | {T:g} | {a:.4f} | {b:.4f} | "
                  f"{100 * (b / a - 1):+.2f}% | {cd[kept].max() - cd[kept].min():.3f} |",
                  flush=True)


if __name__ == "__main__":
    main()
