"""The M2P of a periodic level against an unbounded one, on the same particles.

Every node of a 512^2 lattice is a particle (262,144, as in the periodic Taylor-Green
scene), with the same displacements on both levels: a periodic level read from its
(n, n) velocity box, whose stencils near the edge wrap their indices, and an unbounded
level holding the same particles read from a box with a margin around them. A third
case reads the periodic level through the unbounded kernels and the margined box, so
that the cost of the wrap is seen apart from the level and the box; with ``--other``
(a copy of the package, as for ``ab_step.py``) the other version's periodic kernels
read the periodic level too. Calls of the cases alternate (so that they see the same
load); prints min and median ms of each, for smooth (constant) and random
displacements.

    python benchmarks/periodic_m2p.py [--size 512] [--rounds 15] [--calls 10]
                                      [--other /tmp/base/taichi_mr]

About 20 s on 2 cores.
"""

import argparse
import time

import numpy as np
import taichi as ti

from taichi_mr import backend
from taichi_mr.lattice import support
from taichi_mr.lattice.level import Level
from taichi_mr.operators.advection import displace
from taichi_mr.operators.transfer import transfer_kernels
from ab_step import import_other

MARGIN = 4          # box nodes beyond the particles: the reach of an M'4 stencil


def particles_level(n: int, periodic: bool, omega: np.ndarray, displacement: np.ndarray):
    """A level holding n x n particles of these strengths and displacements, from node
    (0, 0) when periodic and (n / 2, n / 2) when unbounded; the level and that node.
    The displacements are read at the nodes as a stage velocity and applied with
    coefficient 1, as the step's push applies its stages."""
    offset = 0 if periodic else n // 2
    shape = (n, n) if periodic else (2 * n, 2 * n)
    level = Level(1.0 / n, (0.0, 0.0), shape, periodic=periodic, block=8)
    support.write_dense(level, omega, offset, offset)
    s = level.storage
    shift = [np.ascontiguousarray(displacement[..., axis]) for axis in range(2)]
    transfer_kernels("mp4", periodic).interpolate_box_to_level(
        level, s.stage_velocity[0], *shift, offset, offset, n, n, 0.0)
    displace(s.omega, s.displacement, *s.stage_velocity, np.array([1.0, 0, 0, 0]))
    return level, offset


def cases(n: int, displacement: np.ndarray, rng, other=None) -> dict:
    """The M2P calls, by name (the other version's ``transfer_kernels`` too, if given)."""
    omega = 1 + rng.random((n, n))
    periodic, _ = particles_level(n, True, omega, displacement)
    unbounded, offset = particles_level(n, False, omega, displacement)
    wrapped = transfer_kernels("mp4", True)
    straight = transfer_kernels("mp4", False)
    side = n + 2 * MARGIN
    u_box, v_box = rng.random((n, n)), rng.random((n, n))
    u_margin, v_margin = rng.random((side, side)), rng.random((side, side))
    largest = float(np.abs(displacement).max())

    def read(kernels, level, u, v, i0, nx):
        velocity = level.storage.stage_velocity[0]
        return lambda: kernels.interpolate_box_to_level(level, velocity, u, v, i0, i0,
                                                        nx, nx, largest)

    calls = {
        "periodic level, wrapping kernels": read(wrapped, periodic, u_box, v_box, 0, n),
        "periodic level, box with a margin": read(straight, periodic, u_margin, v_margin,
                                                  -MARGIN, side),
        "unbounded level, box with a margin": read(straight, unbounded, u_margin, v_margin,
                                                   offset - MARGIN, side),
    }
    if other is not None:
        calls["periodic level, the other's kernels"] = read(other("mp4", True), periodic,
                                                            u_box, v_box, 0, n)
    return calls


def timings(calls: dict, rounds: int, repeats: int) -> dict:
    """Seconds of each call, the cases alternating round by round."""
    times = {name: [] for name in calls}
    for call in calls.values():
        call()
    ti.sync()
    for _ in range(rounds):
        for name, call in calls.items():
            for _ in range(repeats):
                start = time.perf_counter()
                call()
                ti.sync()
                times[name].append(time.perf_counter() - start)
    return times


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=512)
    parser.add_argument("--rounds", type=int, default=15)
    parser.add_argument("--calls", type=int, default=10, help="calls of a case a round")
    parser.add_argument("--other", help="another version's package folder")
    args = parser.parse_args()
    backend.ensure_initialized()
    other = None
    if args.other:
        other = import_other(args.other).operators.transfer.transfer_kernels
    n = args.size
    rng = np.random.default_rng(0)
    displacements = {"smooth": np.full((n, n, 2), 0.3),
                     "random": rng.uniform(-0.4, 0.4, (n, n, 2))}
    print(f"M2P of {n * n:,} particles, ms (min / median of "
          f"{args.rounds * args.calls} calls each)")
    for kind, displacement in displacements.items():
        times = timings(cases(n, displacement, rng, other), args.rounds, args.calls)
        for name, seconds in times.items():
            print(f"  {kind:6s}  {name:36s} {1e3 * min(seconds):6.2f} / "
                  f"{1e3 * np.median(seconds):6.2f}")


if __name__ == "__main__":
    main()
