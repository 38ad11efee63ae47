"""Memory of a particle level: resident bytes per active particle, measured.

Every level of a hierarchy (``multiresolution.mode = "amr"``) is a
:class:`~taichi_mr.lattice.level.Level`, the same as a uniform run's. This script
builds one level with the lattice of the finest level of ``elliptical-vortex-amr``
(16,384 nodes per axis, blocks of 16), writes every field of its blocks (the particle
state) on a square of ``n`` x ``n`` nodes for growing ``n``, and reads the
process's resident set size (``/proc/self/statm``) after each. The slope of the resident growth
against the active nodes is what one more particle costs on a level (the fields
placed in its blocks, and Taichi's allocator); it is compared with the fields' own
bytes. Linux only.

    python benchmarks/amr_memory.py          # n = 256 ... 2048; under a minute
    python benchmarks/amr_memory.py --stages 4 --rates 4   # a viscous RK4 level

``--stages`` and ``--rates`` are the stage velocities and PSE stage rates a node keeps
(default 2 and 0: the inviscid RK2 level of ``elliptical-vortex-amr``).
"""

import argparse
import os

import numpy as np
import taichi as ti

from taichi_mr import backend
from taichi_mr.lattice.level import Level

PAGE = os.sysconf("SC_PAGE_SIZE")


def resident_bytes() -> int:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * PAGE


@ti.kernel
def _fill(field: ti.template(), n: ti.i32):
    for i, j in ti.ndrange(n, n):
        field[i, j] = field[i, j] + 1


def fill(level, n: int) -> None:
    """Write every field placed in the level's blocks on n x n nodes (a run touches
    them all: the stage velocities every step, the PSE rates when viscous)."""
    for field in level.storage.node_fields():
        _fill(field, n)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[256, 512, 1024, 1536, 2048])
    parser.add_argument("--stages", type=int, default=2)
    parser.add_argument("--rates", type=int, default=0)
    args = parser.parse_args()
    backend.init("cpu", "f64")
    level = Level(0.0025, (-20.48, -20.48), (16384, 16384), block=16, stages=args.stages,
                  rates=args.rates)
    fill(level, 16)                   # compile, first blocks
    base = resident_bytes()
    nodes, growth = [], []
    print("| active nodes | resident growth MB | growth / node (bytes) |")
    print("|---|---|---|")
    for n in args.sizes:
        fill(level, n)
        grown = resident_bytes() - base
        nodes.append(n * n)
        growth.append(grown)
        print(f"| {n * n:,} | {grown / 1e6:.1f} | {grown / (n * n):.0f} |")
    slope, intercept = np.polyfit(nodes, growth, 1)
    print(f"\nslope: {slope:.0f} bytes per particle per level (fields placed in the blocks: "
          f"{level.storage.node_bytes()} bytes); intercept {intercept / 1e6:.1f} MB")
    level.close()


if __name__ == "__main__":
    main()
