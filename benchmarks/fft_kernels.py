"""Time of the free-space FFT kernels' precomputation for a sequence of box shapes.

A simulation whose support moves meets new box shapes; each needs the FFT kernels of
:class:`taichi_mr.velocity.freespace.FreeSpaceSolver` (``prepare``) before its first
solve. This script prepares the shapes in the order given, in one solver (so that
what a shape can reuse from the ones before it is reused, as in a run), and prints
the seconds each took and one velocity solve on the shape after it. With ``--other``
the same sequence runs first in another copy of the package (e.g. ``git worktree add
/tmp/base <commit>``), from a cold cache too.

    python benchmarks/fft_kernels.py [--h 0.0009765625] [--shapes 384x320 768x640 \\
        1536x3072 1792x3072] [--workers 2] [--other /tmp/base/taichi_mr]
"""

import argparse
import importlib.util
import os
import time

from taichi_mr.velocity import freespace


def load_other(package: str):
    """The freespace module of another copy of the package."""
    path = os.path.join(package, "velocity", "freespace.py")
    spec = importlib.util.spec_from_file_location("freespace_other", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def time_shapes(module, h: float, shapes, workers: int) -> list:
    """(shape, prepare s, solve s) for each shape, in order, in one solver."""
    solver = module.FreeSpaceSolver(h, workers, cache_size=len(shapes))
    rows = []
    for nx, ny in shapes:
        start = time.perf_counter()
        solver.prepare(nx, ny)
        prepared = time.perf_counter() - start
        work = solver.workspace(nx, ny)
        work[nx // 2, ny // 2] = 1.0
        start = time.perf_counter()
        solver.velocity(work, nx, ny)
        rows.append(((nx, ny), prepared, time.perf_counter() - start))
    return rows


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--h", type=float, default=1 / 1024)
    parser.add_argument("--shapes", nargs="+",
                        default=["384x320", "768x640", "1536x3072", "1792x3072"])
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--other", help="another taichi_mr package folder, timed first")
    args = parser.parse_args()
    shapes = [tuple(int(n) for n in s.split("x")) for s in args.shapes]
    versions = [("this", freespace)]
    if args.other:
        versions.insert(0, ("other", load_other(args.other)))
    print(f"h = {args.h:g}, {args.workers} workers, load {os.getloadavg()[0]:.2f}")
    print(f"{'version':>8} {'box':>11} {'prepare s':>10} {'solve s':>8}")
    for name, module in versions:
        for (nx, ny), prepared, solved in time_shapes(module, args.h, shapes, args.workers):
            print(f"{name:>8} {f'{nx}x{ny}':>11} {prepared:10.2f} {solved:8.2f}")
    print(f"load {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
