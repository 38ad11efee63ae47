"""Start-up cost of a scene: building it, its first steps (Taichi compiles the kernels
they use) and the steps after.

    python benchmarks/startup.py [--scene elliptical-vortex-amr] [--set KEY=VALUE ...]
                                 [--steps 2]

Prints the seconds spent building the simulation, in its first ``--steps`` steps and in
as many steps after them. The default is the nested scene of docs/performance.md
("Compile time"). Taichi's offline cache keeps compiled kernels between processes but
not the transformation of their Python source; ``TI_OFFLINE_CACHE=0`` turns it off (a
fresh machine's first run).
"""

import argparse
import time

import taichi_mr as tm
from taichi_mr.scenes.loader import parse_override

NESTED = ["discretization.h=0.02", "multiresolution.levels=2", "discretization.block=8",
          "multiresolution.refine_tolerance=5e-3"]


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scene", default="elliptical-vortex-amr")
    parser.add_argument("--set", action="append", default=None, metavar="KEY=VALUE",
                        help="scene overrides (default: the nested scene's)")
    parser.add_argument("--steps", type=int, default=2)
    args = parser.parse_args()
    overrides = dict(parse_override(item) for item in (args.set or NESTED))
    tm.backend.init()
    start = time.perf_counter()
    sim = tm.Simulation(tm.load_scene(args.scene, overrides))
    marks = [time.perf_counter()]
    for _ in range(2):
        for _ in range(args.steps):
            sim.step()
        marks.append(time.perf_counter())
    build, first, after = marks[0] - start, marks[1] - marks[0], marks[2] - marks[1]
    print(f"{args.scene}: build {build:.1f} s, first {args.steps} steps {first:.1f} s, "
          f"next {args.steps} steps {after:.2f} s")


if __name__ == "__main__":
    main()
