"""The floor of the uniform step's stencil work, against #11's 20x budget, in one run.

Issue #11 asks the Taichi particle work of the uniform RK2 step at 512^2 (everything
but the FFTs) to take at most 1/20 of the NumPy baseline's. Of that work, three passes
evaluate a particle's full M'4 stencil (16 nodes): the P2M of the second stage and
the remesh (scatters) and the M2P of the second stage (a gather of u and v); the
first stage's transfers are copies. This script measures those three passes written
at their simplest, as a lower bound for any Taichi step of this structure: the same
particles (the nonzero nodes of the elliptical vortex at 512^2 after a few steps, with
a second-stage displacement of the Taichi run), on dense Taichi fields of the step's
box (no sparse blocks, no tiles' bookkeeping, no atomics: a scatter runs over strips
of rows in two colours, each strip serially), with the step's own branch-free stencil
weights (``RemeshKernel.stencil_weights``). It prints, in ms:

- ``numpy particle`` and ``taichi particle``: both implementations' particle work per
  step, medians of ``numpy_baseline.timings`` stepped in lockstep in this run;
- ``budget``: numpy particle / 20;
- ``scatter``, ``gather`` (best of the repeats) and ``floor`` = 2 scatter + gather.

    python benchmarks/stencil_floor.py [--size 512] [--steps 7] [--repeats 30]

About 30 s on 2 cores.
"""

import argparse
import math
import time

import numpy as np
import taichi as ti

import taichi_mr as tm
from numpy_baseline import scene_for, timings
from taichi_mr.kernels.remeshing import get_remesh_kernel


def stage_two_particles(size: int):
    """(omega, displacement, u, v, largest) on the dense box of a second RK2 stage of
    the elliptical vortex at ``size``^2 after three steps: the vorticity and the
    displacement of the Taichi run's particles (zero off the support), the box
    velocity the stage interpolates, the largest displacement in nodes."""
    with tm.Simulation(scene_for(size)) as sim:
        for _ in range(3):
            sim.step()
        dt = sim.stable_dt()          # solves the first stage, particles on their nodes
        sim.model._displace(dt / sim.model.h * sim.model.scheme.a[1, :1])
        box = sim.model.support_box()
        i0, j0, nx, ny = box
        u, v = sim.model._stage_velocity(box, 1)
        s = sim.model.level.storage
        nodes = s.omega.to_numpy()[i0:i0 + nx, j0:j0 + ny]
        moved = s.displacement.to_numpy()[i0:i0 + nx, j0:j0 + ny]
        largest = float(np.abs(moved).max())
        return nodes, moved, np.array(u[:nx, :ny]), np.array(v[:nx, :ny]), largest


def build_passes(kernel, shape, strip: int):
    """Dense fields of ``shape`` and the scatter and gather kernels over them."""
    real = tm.backend.real_dtype()
    omega, box, u, v = (ti.field(real, shape) for _ in range(4))
    displacement, velocity = (ti.Vector.field(2, real, shape) for _ in range(2))
    weights = kernel.stencil_weights
    width, reach = kernel.width, kernel.support - 1
    nx, ny = shape

    @ti.func
    def stencil(i, j):
        offset = displacement[i, j]
        whole = ti.floor(offset)
        base = ti.Vector([i, j]) + ti.cast(whole, ti.i32) - reach
        frac = offset - whole
        return base, weights(frac[0]), weights(frac[1])

    @ti.kernel
    def scatter(colour: ti.i32):
        for s in range((nx // strip + 2 - colour) // 2):
            first = (2 * s + colour) * strip
            for i in range(first, ti.min(first + strip, nx)):
                for j in range(ny):
                    w = omega[i, j]
                    if w != 0:
                        base, wx, wy = stencil(i, j)
                        for a in ti.static(range(width)):
                            row = w * wx[a] * wy
                            old = ti.Vector([box[base[0] + a, base[1] + b]
                                             for b in ti.static(range(width))])
                            for b in ti.static(range(width)):
                                box[base[0] + a, base[1] + b] = old[b] + row[b]

    @ti.kernel
    def gather():
        for i, j in omega:
            if omega[i, j] != 0:
                base, wx, wy = stencil(i, j)
                value = ti.Vector([0.0, 0.0])
                for a in ti.static(range(width)):
                    row = ti.Vector([0.0, 0.0])
                    for b in ti.static(range(width)):
                        row += ti.Vector([u[base[0] + a, base[1] + b],
                                          v[base[0] + a, base[1] + b]]) * wy[b]
                    value += row * wx[a]
                velocity[i, j] = value

    def scatter_both_colours():
        box.fill(0)
        scatter(0)
        scatter(1)

    return (omega, displacement, u, v), scatter_both_colours, gather


def best(run, repeats: int) -> float:
    """Least wall time of ``repeats`` calls (after one untimed call), in seconds."""
    run()
    ti.sync()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        run()
        ti.sync()
        times.append(time.perf_counter() - start)
    return min(times)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=512)
    parser.add_argument("--steps", type=int, default=7, help="lockstep steps timed")
    parser.add_argument("--repeats", type=int, default=30)
    args = parser.parse_args()
    tm.backend.init()
    r = timings(args.size, args.steps)
    numpy_particle, taichi_particle = r["numpy"]["particle"], r["taichi"]["particle"]

    nodes, moved, u, v, largest = stage_two_particles(args.size)
    kernel = get_remesh_kernel("mp4")
    strip = 2 * (math.ceil(largest) + kernel.support)   # strips of a colour never overlap
    fields, scatter, gather = build_passes(kernel, nodes.shape, strip)
    for target, values in zip(fields, (nodes, moved, u, v)):
        target.from_numpy(np.ascontiguousarray(values))
    scatter_time, gather_time = best(scatter, args.repeats), best(gather, args.repeats)
    floor = 2 * scatter_time + gather_time

    particles = int(np.count_nonzero(nodes))
    print(f"{args.size}^2: {particles} particles, box {nodes.shape[0]}x{nodes.shape[1]}, "
          f"largest displacement {largest:.1f} nodes, strips of {strip} rows")
    print(f"  numpy particle {1e3 * numpy_particle:6.1f} ms   taichi particle "
          f"{1e3 * taichi_particle:6.1f} ms   ({numpy_particle / taichi_particle:.2f}x)")
    print(f"  budget (numpy particle / 20) {1e3 * numpy_particle / 20:6.2f} ms")
    print(f"  dense floor: scatter {1e3 * scatter_time:.2f} ms, gather "
          f"{1e3 * gather_time:.2f} ms; 2 scatters + 1 gather {1e3 * floor:.2f} ms = "
          f"{floor / (numpy_particle / 20):.2f}x the budget, "
          f"{floor / taichi_particle:.0%} of the Taichi particle work")


if __name__ == "__main__":
    main()
