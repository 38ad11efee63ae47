"""Every built-in scene stepped by two versions of taichi_mr in one process: same fields?

The check of a refactoring that must not change the numerics: each scene is built by
both versions (the other one a copy of the package, e.g. from ``git worktree add
/tmp/base <commit>``, imported under its own name as in ``ab_step.py``), both take
``--steps`` steps in turn from the same start, and the script prints per scene whether
the fields (a hierarchy's composite, a mapped lattice's nodal values, a 1D run's u)
and the sequence of time steps agree to the bit, and the min / median wall time of a
step of each version with their ratio (this over other).

    python benchmarks/ab_scenes.py --other /tmp/base/taichi_mr [--steps 20]
                                   [--scenes perlman lamb-oseen ...]

Takes about five minutes for every scene at 20 steps on two cores.
"""

import argparse
import os
import time

import numpy as np

import taichi_mr as tm
from ab_step import import_other, view
from taichi_mr.scenes.loader import list_scenes


def fields(sim) -> list:
    """The arrays that hold a simulation's state, for either version's API."""
    model = getattr(sim, "model", sim)
    if model.dimension == 1:
        x, values = model.line_fields()
        return [x, values["u"]]
    return [np.asarray(a) for a in view(sim)()]


def agreement(first: list, second: list) -> str:
    """'True' when every array agrees to the bit, else the largest difference."""
    if [a.shape for a in first] != [b.shape for b in second]:
        return f"False (shapes {[a.shape for a in first]} and {[b.shape for b in second]})"
    if all(np.array_equal(a, b) for a, b in zip(first, second)):
        return "True"
    worst = max(np.abs(a - b).max() / max(np.abs(a).max(), 1e-300)
                for a, b in zip(first, second))
    return f"False (max difference {worst:.1e} of the largest value)"


def compare(modules: dict, name: str, steps: int) -> None:
    sims = {label: module.Simulation(module.load_scene(name)) for label, module in modules.items()}
    dts = {label: [] for label in sims}
    times = {label: [] for label in sims}
    load = os.getloadavg()[0]
    for n in range(steps):
        for label in (list(sims) if n % 2 == 0 else list(sims)[::-1]):
            started = time.perf_counter()
            dts[label].append(sims[label].step())
            times[label].append(1e3 * (time.perf_counter() - started))
    other, this = sims.values()
    ms = {label: (min(t[2:] or t), float(np.median(t[2:] or t))) for label, t in times.items()}
    print(f"{name:26} fields {agreement(fields(other), fields(this)):5}  dt "
          f"{dts['other'] == dts['this']!s:5}  ms other {ms['other'][0]:8.1f} / "
          f"{ms['other'][1]:8.1f}  this {ms['this'][0]:8.1f} / {ms['this'][1]:8.1f}  "
          f"median ratio {ms['this'][1] / ms['other'][1]:.3f}  load {load:.2f}", flush=True)
    for sim in sims.values():
        sim.close()


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--other", required=True, help="folder of the other taichi_mr")
    parser.add_argument("--steps", type=int, default=20)
    parser.add_argument("--scenes", nargs="+", help="scene names (default: every built-in)")
    args = parser.parse_args()
    tm.backend.init()
    modules = {"other": import_other(args.other), "this": tm}
    names = args.scenes or [name for name, _ in list_scenes()]
    print(f"{args.steps} steps of each version per scene (timing: steps 3 on)")
    for name in names:
        compare(modules, name, args.steps)


if __name__ == "__main__":
    main()
