"""Cost per particle-step of nested levels against one uniform level, whole runs.

Two cases, each run uniform at the hierarchy's finest spacing and on the hierarchy, in
one process, one after the other, each after a compiling run to ``--warm`` of its end
time (a hierarchy compiles the kernels of a level when the level first holds
particles: in ``elliptical-vortex-amr`` the third one at step 60; the pooled lattices
of the warm run serve the timed one):

- ``pair``: a Gaussian vortex of core 0.05 and circulation 1 at the origin beside one
  of core 0.5 and circulation 2 at (1.2, 0), inviscid, M'6, Lagrangian CFL 0.1, to
  t = 0.3; three levels from h = 0.02 (finest 0.005), refine tolerance 1e-3, buffer 2;
- ``elliptical``: the built-in ``elliptical-vortex-amr`` scene to t = 1.5 against the
  uniform elliptical vortex at its finest spacing (0.01, M'6, CFL 0.1).

Printed per run: steps, wall seconds of stepping, mean particles (the nodes holding
vorticity, every level's, sampled every ``--sample`` steps outside the timed steps:
coarse nodes under a finer level that hold none are not counted), microseconds per
particle-step, its ratio to the uniform run's, the largest difference of the final
composite field from the uniform one (relative to the uniform peak; the hierarchy's
field read on the finest level's nodes), and per stage timer its share of the
stepping and the nested stage's cost per particle-step over the uniform stage's.

    python benchmarks/amr_cost.py                 # both cases, about 7 minutes
    python benchmarks/amr_cost.py --cases pair --end 0.1
"""

import argparse
import os
import time

import numpy as np

import taichi_mr as tm
from taichi_mr.lattice import support

PAIR = {
    "description": "a small vortex beside a large one",
    "time": {"end": 0.3, "lagrangian_cfl": 0.1},
    "discretization": {"h": 0.005, "remesh_kernel": "mp6"},
    "domain": {"capacity": 2048},
    "initial": {"vortex": [
        {"kind": "gaussian", "center": [0.0, 0.0], "core": 0.05, "circulation": 1.0},
        {"kind": "gaussian", "center": [1.2, 0.0], "core": 0.5, "circulation": 2.0}]},
}
PAIR_AMR = {"discretization.h": 0.02, "domain.capacity": 512, "multiresolution.mode": "amr",
            "multiresolution.levels": 3, "multiresolution.refine_tolerance": 1e-3,
            "multiresolution.buffer": 2}
ELLIPTICAL_UNIFORM = {"discretization.h": 0.01, "discretization.remesh_kernel": "mp6",
                      "discretization.remesh_scheme": "tensor",
                      "time.lagrangian_cfl": 0.1, "domain.capacity": 1024}


def cases(end: float | None) -> dict:
    """Per case: (uniform scene, hierarchy scene)."""
    pair = tm.Scene.from_dict(PAIR)
    out = {"pair": (pair, pair.with_overrides(PAIR_AMR)),
           "elliptical": (tm.load_scene("elliptical-vortex", ELLIPTICAL_UNIFORM),
                          tm.load_scene("elliptical-vortex-amr"))}
    if end is not None:
        out = {name: tuple(s.with_overrides({"time.end": end}) for s in scenes)
               for name, scenes in out.items()}
    return out


def held_particles(sim) -> int:
    """Nodes holding vorticity, on every level."""
    levels = sim.model.levels if hasattr(sim.model, "levels") else [sim.model.level]
    held = 0
    for level in levels:
        bounds = support.active_node_bounds(level)
        if bounds is not None:
            i0, j0, i1, j1 = bounds
            held += int(np.count_nonzero(support.read_dense(level, i0, j0, i1 - i0, j1 - j0)))
    return held


def finest_field(sim):
    """(x0, y0, h, values): the field on the finest nodes over its support."""
    if hasattr(sim.model, "composite"):
        x, y, values = sim.model.composite()
        h = sim.model.levels[-1].h
    else:
        x, y, values = sim.model.lattice_vorticity()
        h = sim.model.h
    return float(x[0, 0]), float(y[0, 0]), h, values


def difference(a, b) -> float:
    """max |a - b| over the nodes both fields hold, relative to max |b| (the fields
    are zero beyond their boxes)."""
    (ax, ay, h, av), (bx, by, _, bv) = a, b
    di, dj = int(round((ax - bx) / h)), int(round((ay - by) / h))
    nx, ny = bv.shape
    grown = np.zeros((max(nx, av.shape[0] + max(di, 0)) + max(-di, 0),
                      max(ny, av.shape[1] + max(dj, 0)) + max(-dj, 0)))
    oi, oj = max(-di, 0), max(-dj, 0)
    grown[oi:oi + nx, oj:oj + ny] -= bv
    grown[oi + di:oi + di + av.shape[0], oj + dj:oj + dj + av.shape[1]] += av
    return float(np.abs(grown).max() / np.abs(bv).max())


def run(scene, sample: int, warm: float) -> dict:
    """Step ``scene`` to its end after a compiling run to ``warm`` of it; the figures
    printed (see the module docstring)."""
    with tm.Simulation(scene.with_overrides({"time.end": warm * scene.get("time.end")})) as w:
        w.run()
        w.step()
    sim = tm.Simulation(scene)
    counts = []
    while sim.time < sim.end_time:
        if sim.step_count % sample == 0:
            counts.append(held_particles(sim))
        sim.step(until=sim.end_time)
    particles = float(np.mean(counts))
    result = {"steps": sim.step_count, "wall": sim.wall_time, "particles": particles,
              "us": 1e6 * sim.wall_time / (particles * sim.step_count),
              "stages": sim.timers.as_dict(), "field": finest_field(sim)}
    sim.close()
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", nargs="+", default=["pair", "elliptical"])
    parser.add_argument("--end", type=float, default=None, help="end time of every run")
    parser.add_argument("--sample", type=int, default=10)
    parser.add_argument("--warm", type=float, default=0.5,
                        help="the compiling run's end, a fraction of the timed run's")
    args = parser.parse_args()
    for name in args.cases:
        uniform_scene, amr_scene = cases(args.end)[name]
        load = os.getloadavg()[0]
        began = time.perf_counter()
        uniform = run(uniform_scene, args.sample, args.warm)
        amr = run(amr_scene, args.sample, args.warm)
        print(f"\n{name} to t = {uniform_scene.get('time.end'):g} (load {load:.1f}-"
              f"{os.getloadavg()[0]:.1f}, {time.perf_counter() - began:.0f} s in all)")
        print("| run | steps | wall s | mean particles | us / particle-step | ratio | "
              "max difference of the peak |")
        print("|---|---|---|---|---|---|---|")
        for label, r in (("uniform", uniform), ("nested", amr)):
            diff = difference(r["field"], uniform["field"]) if r is amr else 0.0
            print(f"| {label} | {r['steps']} | {r['wall']:.1f} | {r['particles']:,.0f} | "
                  f"{r['us']:.2f} | {r['us'] / uniform['us']:.2f} | {diff:.1e} |")
        print_stages(uniform, amr)


def print_stages(uniform: dict, amr: dict) -> None:
    """Each stage timer's share of the stepping in both runs, and the nested stage's
    cost per particle-step over the uniform stage's (its ratio)."""
    def per_particle_step(r, stage):
        return r["stages"].get(stage, 0.0) / (r["particles"] * r["steps"])

    stages = sorted(set(uniform["stages"]) | set(amr["stages"]),
                    key=lambda stage: -amr["stages"].get(stage, 0.0))
    print("| stage | uniform share | nested share | nested / uniform per particle-step |")
    print("|---|---|---|---|")
    for stage in stages:
        if max(r["stages"].get(stage, 0.0) / r["wall"] for r in (uniform, amr)) < 0.005:
            continue
        base = per_particle_step(uniform, stage)
        ratio = f"{per_particle_step(amr, stage) / base:.2f}" if base > 0 else "-"
        print(f"| {stage} | {100 * uniform['stages'].get(stage, 0.0) / uniform['wall']:.1f}% | "
              f"{100 * amr['stages'].get(stage, 0.0) / amr['wall']:.1f}% | {ratio} |")


if __name__ == "__main__":
    main()
