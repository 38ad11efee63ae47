"""Stiff diffusion: explicit PSE against the heat kernel, and against no diffusion.

The heat kernel is ``discretization.diffusion = "heat-kernel"``, the exact exponential
of the fourth-order lattice Laplacian (docs/numerics.md). Three cases, every run in
one process after a compiling run of the same scene:

- ``lamb-oseen``: a Lamb-Oseen vortex (Gamma = 1, core 0.2) at nu = 1, h = 0.02, to
  t = 1 (and to t = 0.02), with ``discretization.diffusion`` = pse (explicit sub-steps,
  and ``pse_integrator = "rkl2"``) and heat-kernel, and
  the same vortex inviscid over the same interval. Printed per run: steps, wall seconds
  of stepping, mean particles (counted after each step), microseconds per
  particle-step and its ratio to the inviscid run's, and the largest difference from
  the exact field at the end, relative to its peak;
- ``pair``: two Lamb-Oseen vortices (Gamma = 1, core 0.2) at (-0.3, 0) and (0.3, 0),
  nu = 0.05, to t = 1, where advection and diffusion do not commute: both diffusions at
  h = 0.02 and the Lagrangian step (nu dt / h^2 about 14), and the heat kernel with fixed
  steps of half and a quarter of it, against a reference (heat kernel, h = 0.01,
  dt = 0.002); the difference is taken on the reference's even nodes, which are the
  h = 0.02 nodes;
- ``nested``: the same vortex at nu = 0.1 on two nested levels (h = 0.04 and 0.02)
  to t = 0.5, PSE by explicit sub-steps and by RKL2, the heat kernel (the nested
  levels' default since session 17), and inviscid, on the error of the
  field sampled at random points within 0.6 of the centre;
- ``taylor-green``: viscous Taylor-Green (nu = 0.01) at 512^2 for ``--steps`` steps with
  both diffusions: milliseconds per step, PSE sub-steps, and the largest difference from
  the exact decaying cell, relative to its peak.

    python benchmarks/stiff_diffusion.py                  # about 4 minutes
"""

import argparse
import math
import os

import numpy as np

import taichi_mr as tm
from taichi_mr.scenes.initial import build_vortices

STIFF = {"flow.viscosity": 1.0, "discretization.h": 0.02, "initial.vortex.0.core": 0.2,
         "initial.vortex.0.circulation": 1.0, "initial.vortex.0.center": [0.0, 0.0],
         "domain.capacity": 2048}


def lamb_oseen_exact(sim, x, y):
    """The centred Lamb-Oseen vortex (Gamma = 1, core 0.2) at the simulation's time."""
    s2 = 0.2**2 + 4 * sim.scene.get("flow.viscosity") * sim.time
    return np.exp(-(x**2 + y**2) / s2) / (math.pi * s2)


def lamb_oseen_error(sim) -> float:
    """max |omega - exact| / max exact on the lattice's nodes."""
    x, y, omega = sim.model.lattice_vorticity()
    exact = lamb_oseen_exact(sim, x, y)
    return float(np.abs(omega - exact).max() / exact.max())


SAMPLES = np.random.default_rng(0).uniform(-0.6, 0.6, (20000, 2))


def sampled_lamb_oseen_error(sim) -> float:
    """The same at random points within 0.6 of the centre (any level kind)."""
    exact = lamb_oseen_exact(sim, SAMPLES[:, 0], SAMPLES[:, 1])
    return float(np.abs(sim.vorticity_at(SAMPLES) - exact).max() / exact.max())


def taylor_green_error(sim) -> float:
    """max |omega - exact| / max |exact| of the decaying Taylor-Green cell."""
    x, y, omega = sim.model.lattice_vorticity()
    cell = build_vortices(sim.scene.vortices)[0]
    exact = cell.vorticity(x, y, sim.time, sim.scene.get("flow.viscosity"))
    return float(np.abs(omega - exact).max() / np.abs(exact).max())


def timed(scene, steps=None, error=None) -> dict:
    """Run ``scene`` (to its end, or ``steps`` steps) after a compiling step."""
    with tm.Simulation(scene) as warm:
        warm.step()
    sim = tm.Simulation(scene)
    counts = []
    while sim.time < sim.end_time and (steps is None or sim.step_count < steps):
        sim.step(until=sim.end_time)
        counts.append(sim.model.particle_count())
    out = {"steps": sim.step_count, "wall": sim.wall_time, "particles": float(np.mean(counts)),
           "substeps": sim.diagnostics(energy=False)["diffusion_substeps"],
           "error": error(sim) if error else math.nan}
    out["us"] = 1e6 * out["wall"] / (out["particles"] * out["steps"])
    sim.close()
    return out


def print_runs(title: str, results: dict) -> None:
    """One row per run: cost per particle-step against the first (inviscid) run's."""
    print(f"\n{title}")
    print("| run | steps | wall s | mean particles | us / particle-step | ratio | "
          "PSE sub-steps or RKL2 stages (last step) | error |")
    print("|---|---|---|---|---|---|---|---|")
    base = next(iter(results.values()))["us"]
    for name, r in results.items():
        print(f"| {name} | {r['steps']} | {r['wall']:.2f} | {r['particles']:,.0f} | "
              f"{r['us']:.2f} | {r['us'] / base:.1f} | {r['substeps']} | {r['error']:.1e} |")


def lamb_oseen(end: float) -> None:
    pse = {**STIFF, "discretization.diffusion": "pse"}
    runs = {"inviscid": {**STIFF, "flow.viscosity": 0.0},
            "pse": pse, "pse, rkl2": {**pse, "discretization.pse_integrator": "rkl2"},
            "heat-kernel": {**STIFF, "discretization.diffusion": "heat-kernel"}}
    results = {name: timed(tm.load_scene("lamb-oseen", {**o, "time.end": end}),
                           error=lamb_oseen_error if name != "inviscid" else None)
               for name, o in runs.items()}
    print_runs(f"Lamb-Oseen, nu = 1, h = 0.02, to t = {end:g}", results)


def nested() -> None:
    amr = {**STIFF, "flow.viscosity": 0.1, "discretization.h": 0.04, "time.end": 0.5,
           "domain.capacity": 512, "multiresolution.mode": "amr", "multiresolution.levels": 2}
    pse = {**amr, "discretization.diffusion": "pse"}
    runs = {"inviscid": {**amr, "flow.viscosity": 0.0}, "pse": pse,
            "pse, rkl2": {**pse, "discretization.pse_integrator": "rkl2"},
            "heat-kernel": amr}
    results = {name: timed(tm.load_scene("lamb-oseen", o),
                           error=sampled_lamb_oseen_error if name != "inviscid" else None)
               for name, o in runs.items()}
    print_runs("Lamb-Oseen, nu = 0.1, two nested levels (h = 0.04, 0.02), to t = 0.5",
               results)


PAIR = {"flow.viscosity": 0.05, "discretization.h": 0.02, "time.end": 1.0,
        "domain.capacity": 1024,
        "initial.vortex": [{"kind": "lamb-oseen", "center": [-0.3, 0.0], "core": 0.2,
                            "circulation": 1.0},
                           {"kind": "lamb-oseen", "center": [0.3, 0.0], "core": 0.2,
                            "circulation": 1.0}]}


def pair_field(overrides: dict):
    """(wall s, steps, the final field on the h = 0.02 nodes of [-2.5, 2.5]^2)."""
    scene = tm.load_scene("lamb-oseen", {**PAIR, **overrides})
    with tm.Simulation(scene) as warm:
        warm.step()
    with tm.Simulation(scene) as sim:
        sim.run()
        x, y, omega = sim.model.lattice_vorticity()
        stride = int(round(0.02 / sim.model.h))
        i = int(round((-2.5 - x[0, 0]) / sim.model.h))
        j = int(round((-2.5 - y[0, 0]) / sim.model.h))
        field = omega[i:i + 250 * stride + 1:stride, j:j + 250 * stride + 1:stride]
        return sim.wall_time, sim.step_count, field


def pair() -> None:
    _, _, reference = pair_field({"discretization.h": 0.01, "domain.capacity": 2048,
                                  "discretization.diffusion": "heat-kernel",
                                  "time.dt": 0.002})
    print("\nLamb-Oseen pair, nu = 0.05, to t = 1, against heat kernel h = 0.01, dt = 0.002")
    print("| run (h = 0.02) | steps | wall s | max difference of the peak |")
    print("|---|---|---|---|")
    wall, steps, field = pair_field({"discretization.diffusion": "pse"})
    lagrangian = 1.0 / steps
    runs = [("PSE, Lagrangian step", wall, steps, field)]
    runs.append(("heat kernel, Lagrangian step",
                 *pair_field({"discretization.diffusion": "heat-kernel"})))
    for fraction in (2, 4):
        runs.append((f"heat kernel, dt = 1 / {fraction * steps}", *pair_field(
            {"discretization.diffusion": "heat-kernel",
             "time.dt": lagrangian / fraction})))
    for name, wall, steps, field in runs:
        error = np.abs(field - reference).max() / np.abs(reference).max()
        print(f"| {name} | {steps} | {wall:.2f} | {error:.2e} |")


def taylor_green(steps: int) -> None:
    base = {"discretization.h": 2 * math.pi / 512, "flow.viscosity": 0.01}
    print(f"\nTaylor-Green 512^2, nu = 0.01, {steps} steps")
    print("| diffusion | ms / step | PSE sub-steps | error |")
    print("|---|---|---|---|")
    for name in ("pse", "heat-kernel"):
        r = timed(tm.load_scene("taylor-green", {**base, "discretization.diffusion": name}),
                  steps=steps, error=taylor_green_error)
        print(f"| {name} | {1e3 * r['wall'] / r['steps']:.1f} | {r['substeps']} | "
              f"{r['error']:.2e} |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=5)
    args = parser.parse_args()
    print(f"load {os.getloadavg()[0]:.1f}")
    lamb_oseen(1.0)
    lamb_oseen(0.02)
    nested()
    pair()
    taylor_green(args.steps)
    print(f"load {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
