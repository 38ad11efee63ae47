"""Viscous Burgers with an adaptive global map (AGM) against uniform particles.

Physics: u_t + u u_x = nu u_xx on [-1, 1], u(+-1) = 0, u(x, 0) = -sin(pi x),
nu = 0.01 / pi (Basdevant et al. 1986). A stationary shock forms at x = 0; at
t = 1.6037 / pi its steepest slope is max |u_x| = 152.00516. Dimensionless as given.

Method: remeshed Lagrangian particles (dx/dt = u, du/dt = nu u_xx) uniform in the
reference coordinate of a cubic B-spline map whose nodes follow the flow and relax
towards equidistribution of an arc-length monitor (taichi_mr.multiresolution.burgers,
docs/agm.md). The uniform particle method is the same code with the identity map.

Command:  .venv/bin/python demos/burgers_agm.py
Run time: about 10 s (the uniform runs take most of it).
Writes:   docs/benchmarks/burgers-agm.png
"""

import time
from pathlib import Path

import matplotlib
import numpy as np

from taichi_mr.multiresolution.adaptive_map import MapAdaptation, MapGuard
from taichi_mr.multiresolution.burgers import (
    BASDEVANT_MAX_SLOPE, BASDEVANT_TIME, BurgersAGM)

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

# -- parameters ------------------------------------------------------------------
CFL = 0.1
AGM_PARTICLES = 127
MAP_CELLS = 16
ADAPTATION = MapAdaptation(monitor="arc-length", alpha=1.0, relaxation_time=0.02,
                           flow_fraction=1.0, smoothing=4, max_ratio=20.0)
GUARD = MapGuard(max_stretch=50.0, max_grading=0.35)
UNIFORM_PARTICLES = (1151, 1279)      # the smallest uniform count within 0.5% is 1279
FIGURE = Path(__file__).resolve().parents[1] / "docs" / "benchmarks" / "burgers-agm.png"


def initial(x):
    """u(x, 0) = -sin(pi x)."""
    return -np.sin(np.pi * x)


def run(label, **kwargs):
    """Run to t = 1.6037/pi, print the figures, return the solver."""
    start = time.perf_counter()
    solver = BurgersAGM(initial=initial, cfl=CFL, **kwargs).run(BASDEVANT_TIME)
    wall = time.perf_counter() - start
    slope = solver.max_slope()
    print(f"{label:8s} particles {solver.particles:5d}  max|u_x| {slope:10.5f}  error "
          f"{100 * (slope / BASDEVANT_MAX_SLOPE - 1):+7.3f}%  steps {solver.steps:4d}  "
          f"re-initialisations {solver.reinitialisations:3d}  wall {wall:6.2f} s")
    return solver


def figure(agm, uniform):
    """u and the physical particle spacing of both runs at t = 1.6037/pi."""
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(7, 7), sharex=True)
    for solver, style, label in ((uniform, "-", "uniform"), (agm, "o", "AGM")):
        x = solver.physical()
        top.plot(x, solver.nodal(), style, ms=3, lw=1,
                 label=f"{label}, {solver.particles} particles")
        bottom.semilogy(0.5 * (x[1:] + x[:-1]), np.diff(x), style, ms=3, lw=1, label=label)
    inset = top.inset_axes([0.62, 0.55, 0.35, 0.4])
    for solver, style in ((uniform, "-"), (agm, "o")):
        inset.plot(solver.physical(), solver.nodal(), style, ms=3, lw=1)
    inset.set_xlim(-0.04, 0.04)
    inset.set_title("shock", fontsize=8)
    top.set_ylabel("u")
    top.set_title(f"Burgers, nu = 0.01/pi, t = 1.6037/pi: max|u_x| AGM {agm.max_slope():.2f}, "
                  f"uniform {uniform.max_slope():.2f} (ref. 152.005)", fontsize=9)
    top.legend(loc="lower left", fontsize=8)
    bottom.set_ylabel("particle spacing in x")
    bottom.set_xlabel("x")
    bottom.legend(fontsize=8)
    fig.tight_layout()
    FIGURE.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(FIGURE, dpi=120)
    print(f"wrote {FIGURE}")


def main():
    agm = run("AGM", particles=AGM_PARTICLES, map_cells=MAP_CELLS, adaptation=ADAPTATION,
              guard=GUARD)
    uniform = [run("uniform", particles=n) for n in UNIFORM_PARTICLES]
    figure(agm, uniform[-1])


if __name__ == "__main__":
    main()
