"""Start-up cost of a scene: building it, its first steps (Taichi compiles the kernels
they use) and the steps after.

    python benchmarks/startup.py [--scene elliptical-vortex-amr] [--set KEY=VALUE ...]
                                 [--steps 2]

Prints the seconds spent building the simulation, in its first ``--steps`` steps and in
as many steps after them. The default is the nested scene of docs/performance.md
("Compile time"). Taichi's offline cache keeps compiled kernels between processes but
not the transformation of their Python source, which is most of a first step's time.
"""

import argparse
import time

import taichi_mr as tm
from taichi_mr.scenes.loader import parse_override

NESTED = ["discretization.h=0.02", "multiresolution.levels=2", "discretization.block=8",
          "multiresolution.refine_tolerance=5e-3"]


def timed(action) -> float:
    start = time.perf_counter()
    action()
    return time.perf_counter() - start


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scene", default="elliptical-vortex-amr")
    parser.add_argument("--set", action="append", default=None, metavar="KEY=VALUE",
                        help="scene overrides (default: the nested scene's)")
    parser.add_argument("--steps", type=int, default=2)
    args = parser.parse_args()
    overrides = dict(parse_override(item) for item in (args.set or NESTED))
    tm.backend.init()
    holder = {}
    build = timed(lambda: holder.setdefault(
        "sim", tm.Simulation(tm.load_scene(args.scene, overrides))))
    sim = holder["sim"]

    def steps():
        for _ in range(args.steps):
            sim.step()

    first, after = timed(steps), timed(steps)
    print(f"{args.scene}: build {build:.1f} s, first {args.steps} steps {first:.1f} s, "
          f"next {args.steps} steps {after:.2f} s")


if __name__ == "__main__":
    main()
