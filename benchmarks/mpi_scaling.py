"""Strong scaling of the elliptical vortex on MPI ranks, and a model of the cost at P
ranks checked against it.

Runs the built-in ``elliptical-vortex`` scene at ``--h`` to ``--end`` as 1 rank of
one thread, 1 rank of two threads and 2 ranks of one thread each (strong scaling),
and on 2 ranks at h / sqrt(2), twice the particles (weak scaling: its speed-up
column is the one-rank step over its step, 1 for perfect weak scaling), each in a
fresh process group, one after the other (Taichi's kernel cache warm from a first short
run on 2 ranks). Each run is timed after its first step (which compiles) and prints
the steps, the seconds per step, the speed-up over the first row, the share of the
FFTs, and the bytes each rank sent per step in halos and transposes.

The model (docs/parallel.md): a step on P ranks takes

    T(P) = T_work(1) / P + messages(P) * latency + bytes(P) / bandwidth,

T_work(1) the one-rank, one-thread step, bytes(P) what the busiest rank sends
(measured here, or from the formulas of docs/parallel.md), and ``--latency`` and
``--bandwidth`` stated (defaults: shared memory on one machine). Its prediction for
the 2-rank row is printed beside the measurement, then its extrapolation to
``--ranks`` ranks and ``--particles`` particles with the network's figures
(``--network-latency``, ``--network-bandwidth``), the box and the step's work scaled
from the measured run.

    python benchmarks/mpi_scaling.py                    # h = 0.005 to t = 1.5
    python benchmarks/mpi_scaling.py --h 0.01 --end 0.3
"""

import argparse
import json
import math
import os
import shutil
import subprocess
import sys

ROOT_OK = {"OMPI_ALLOW_RUN_AS_ROOT": "1", "OMPI_ALLOW_RUN_AS_ROOT_CONFIRM": "1"}
# (name, ranks, threads per rank, spacing factor): strong scaling, then weak scaling
# (twice the particles on twice the ranks)
ROWS = (("1 rank, 1 thread", 1, 1, 1.0), ("1 rank, 2 threads", 1, 2, 1.0),
        ("2 ranks, 1 thread each", 2, 1, 1.0),
        ("2 ranks, 1 thread each, h / sqrt(2)", 2, 1, 2**-0.5))
# messages a rank sends per step with the split remesh on P > 1 ranks: per solve
# (two a step) one deposit, three transposes and two ghost reads per neighbour, per
# sweep (three) one remesh per neighbour, and about 12 reductions of log2 P rounds
HALO_MESSAGES, TRANSPOSES, REDUCTIONS = 2 * (1 + 2) + 3, 2 * 3, 12


def child(h: float, end: float) -> None:
    """One run under this process group: rank 0 prints its figures as JSON."""
    from taichi_mr.parallel.world import world
    from taichi_mr.scenes.loader import load_scene
    from taichi_mr.simulation import Simulation
    scene = load_scene("elliptical-vortex", {"discretization.h": h, "time.end": end})
    with Simulation(scene) as sim:
        sim.step()                       # compiles
        ranks = world()
        ranks.sent.update(halo=0, transpose=0)
        sim.timers.reset()
        first, started = sim.step_count, sim.wall_time
        sim.run()
        steps = max(sim.step_count - first, 1)
        seconds = sim.wall_time - started
        box = sim.model.support_box()
        sent = {k: ranks.max(float(v)) / steps for k, v in ranks.sent.items()}
        fft = ranks.max(sim.timers.seconds["fft"])
        particles = sim.model.particle_count()
    if ranks.root:
        print(json.dumps({"steps": steps, "seconds": seconds, "fft": fft, "box": box,
                          "particles": particles, "sent": sent}))


def run(ranks: int, threads: int, h: float, end: float) -> dict:
    command = [sys.executable, __file__, "--child", "--h", str(h), "--end", str(end)]
    if ranks > 1:
        command = [shutil.which("mpiexec"), "--oversubscribe", "--bind-to", "core", "-n",
                   str(ranks)] + command
    env = os.environ | ROOT_OK | {"TAICHI_MR_THREADS": str(threads)}
    done = subprocess.run(command, check=True, env=env, capture_output=True, text=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


def step_time(work: float, ranks: int, sent: float, latency: float,
              bandwidth: float) -> float:
    """The model's seconds per step on ``ranks`` ranks, ``sent`` bytes each."""
    if ranks == 1:
        return work
    messages = HALO_MESSAGES * 2 + TRANSPOSES * (ranks - 1) + REDUCTIONS * math.log2(ranks)
    return work / ranks + messages * latency + sent / bandwidth


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--h", type=float, default=0.005)
    parser.add_argument("--end", type=float, default=1.5)
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--latency", type=float, default=1e-6, help="seconds (here)")
    parser.add_argument("--bandwidth", type=float, default=5e9, help="bytes/s (here)")
    parser.add_argument("--network-latency", type=float, default=2e-6)
    parser.add_argument("--network-bandwidth", type=float, default=1e10)
    parser.add_argument("--ranks", type=int, default=64)
    parser.add_argument("--particles", type=float, default=1e8)
    args = parser.parse_args()
    if args.child:
        return child(args.h, args.end)
    run(2, 1, args.h, 0.05)                                 # warms the kernel cache
    rows = [(name, ranks, run(ranks, threads, factor * args.h, args.end))
            for name, ranks, threads, factor in ROWS]
    base = rows[0][2]["seconds"] / rows[0][2]["steps"]
    print(f"elliptical vortex, h = {args.h:g}, to t = {args.end:g}, after the first step")
    print("| run | steps | particles | s per step | speed-up | FFT share | "
          "halo MB/step | transpose MB/step | model s per step |")
    print("|---|---|---|---|---|---|---|---|---|")
    for name, ranks, r in rows:
        per_step = r["seconds"] / r["steps"]
        sent = sum(r["sent"].values())
        work = base * r["particles"] / rows[0][2]["particles"]     # the weak row's 2x
        model = step_time(work, ranks, sent, args.latency, args.bandwidth)
        print(f"| {name} | {r['steps']} | {r['particles']:,} | {per_step:.4f} | "
              f"{base / per_step:.2f} | {r['fft'] / r['seconds']:.0%} | "
              f"{r['sent']['halo'] / 1e6:.2f} | {r['sent']['transpose'] / 1e6:.2f} | "
              f"{model:.4f} |")
    # extrapolation: work per particle-step and box per particle as measured; the
    # busiest rank's transposes ~ 3 per solve of 16 nx (my / 2 + 1) / P bytes
    one = rows[0][2]
    scale = args.particles / one["particles"]
    nx, ny = (n * math.sqrt(scale) for n in one["box"][2:])
    fft_share = one["fft"] / one["seconds"]
    growth = (1 - fft_share) + fft_share * math.log(nx * ny) / math.log(
        one["box"][2] * one["box"][3])
    work = base * scale * growth
    p = args.ranks
    transpose = 2 * 3 * 16 * nx * (ny + 1) * (p - 1) / p**2
    halo = 2 * (2 * 6 + 4 * 6) * ny * 8 + 3 * 2 * 6 * ny * 8
    model = step_time(work, p, transpose + halo, args.network_latency,
                      args.network_bandwidth)
    print(f"\nmodel at {p} ranks, {args.particles:.0e} particles (box about {nx:.0f} x "
          f"{ny:.0f}): {work:.2f} s of work a step on one rank, {model:.3f} s a step "
          f"on {p} ({transpose / 1e6:.1f} MB of transposes and {halo / 1e6:.2f} MB of "
          f"halos a rank a step, {args.network_latency:g} s latency, "
          f"{args.network_bandwidth:g} B/s)")


if __name__ == "__main__":
    main()
