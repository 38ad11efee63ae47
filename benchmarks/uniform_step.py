"""Cost of the inviscid unbounded remeshed step, stage by stage.

Runs the elliptical vortex (Koumoutsakos 1997) at about 256^2, 512^2 and 1024^2
active particles, warms up (compilation is excluded), times a number of steps and
prints particle-steps per second, the milliseconds per step of each stage, and the
ratio of the whole step to its velocity solves. ``kernels`` is the precomputation of
the FFT kernels of a box shape not seen before (the rotating ellipse's box grows in
steps of the size ladder, so a timed step may need one); ``fft`` is the transforms
alone, and the ratios use it. The load average is printed with every size.

    python benchmarks/uniform_step.py [--sizes 256 512 1024] [--steps 10] [--scheme rk2]
        [--arch cpu|gpu] [--precision f64|f32] [--png scaling.png]

``--png`` plots the time per step (with and without the precomputation of FFT kernels
for new box shapes, a one-off per shape) and of its FFTs against the particles,
log-log, with N log N through the smallest size for reference.

On a CUDA GPU (``--arch gpu``) the same table is printed with the GPU named; stage
timers synchronise the device at the end of every stage.

Expected run time on 2 cores: about a minute for the default sizes.
"""

import argparse
import math
import os
import subprocess
import time

import taichi_mr as tm
from taichi_mr.lattice import support

ELLIPSE_BOX_AREA = 1.6 * 3.2 * 1.15    # bounding box of the support, with its halo


def scene_for(size: int, scheme: str, arch: str = "cpu", precision: str = "f64") -> dict:
    h = math.sqrt(ELLIPSE_BOX_AREA / size**2)
    return {"discretization": {"h": h}, "time": {"end": 10.0, "scheme": scheme},
            "domain": {"capacity": 8192}, "backend": {"arch": arch, "precision": precision},
            "initial": {"vortex": [{"kind": "elliptical"}]}}


def device_name(arch: str) -> str:
    """The CPU model, or the CUDA device's name (from nvidia-smi when present)."""
    if arch == "gpu":
        try:
            return subprocess.run(["nvidia-smi", "--query-gpu=name", "--format=csv,noheader"],
                                  capture_output=True, text=True, timeout=30).stdout.strip()
        except OSError:
            return "CUDA GPU (nvidia-smi not found)"
    with open("/proc/cpuinfo") as f:
        return next((line.split(":", 1)[1].strip() for line in f
                     if line.startswith("model name")), "CPU")


def measure(size: int, steps: int, scheme: str, arch: str = "cpu",
            precision: str = "f64") -> dict:
    with tm.Simulation(scene_for(size, scheme, arch, precision)) as sim:
        for _ in range(2):
            sim.step()
        sim.timers.reset()
        particles = 0
        start = time.perf_counter()
        for _ in range(steps):
            sim.step()
            particles += support.active_block_count(sim.model.level) * sim.model.level.block**2
        wall = time.perf_counter() - start
        stages = {k: v / steps for k, v in sim.timers.as_dict().items()}
    step = wall / steps
    velocity = stages.get("p2m", 0) + stages.get("fft", 0) + stages.get("m2p", 0)
    return {"size": size, "particles": particles / steps, "step": step,
            "rate": particles / wall, "stages": stages,
            "step_over_fft": step / stages["fft"], "step_over_velocity": step / velocity}


def plot_scaling(rows: list, path: str, title: str) -> None:
    """Time per step (with and without new kernel shapes) and of its FFTs against
    particles, with N log N for reference."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np
    n = np.array([r["particles"] for r in rows])
    kernels = np.array([1e3 * r["stages"].get("kernels", 0.0) for r in rows])
    whole = np.array([1e3 * r["step"] for r in rows])
    fft = np.array([1e3 * r["stages"].get("fft", 0.0) for r in rows])
    fig, ax = plt.subplots(figsize=(5.5, 4), constrained_layout=True)
    ax.loglog(n, whole, "o-", label="step")
    ax.loglog(n, whole - kernels, "^:", label="step less the FFT kernels of new shapes")
    ax.loglog(n, fft, "s-", label="FFTs (two solves)")
    ax.loglog(n, whole[0] * n * np.log(n) / (n[0] * np.log(n[0])), "k--",
              label="N log N through the first step")
    ax.set_xlabel("particles N")
    ax.set_ylabel("ms per step")
    ax.set_title(title)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.savefig(path, dpi=120)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[256, 512, 1024])
    parser.add_argument("--steps", type=int, default=10)
    parser.add_argument("--scheme", default="rk2")
    parser.add_argument("--arch", choices=tm.backend.ARCHS, default="cpu")
    parser.add_argument("--precision", choices=tm.backend.PRECISIONS, default="f64")
    parser.add_argument("--png", help="plot of the time per step against the particles")
    args = parser.parse_args()
    tm.backend.init(args.arch, args.precision)
    rows = []
    names = ["fft", "kernels", "p2m", "m2p", "push", "remesh", "support", "cfl"]
    header = (f"{'target':>7} {'particles':>10} {'step ms':>8} {'Mpart-steps/s':>13} "
              + " ".join(f"{n + ' ms':>9}" for n in names)
              + f" {'step/fft':>8} {'step/vel':>8} {'load':>9}")
    print(f"scheme {args.scheme}, {args.arch} ({device_name(args.arch)}), {args.precision}, "
          f"threads {tm.backend.settings().threads}")
    print(header)
    for size in args.sizes:
        load = os.getloadavg()[0]
        r = measure(size, args.steps, args.scheme, args.arch, args.precision)
        cells = " ".join(f"{1e3 * r['stages'].get(n, 0):9.2f}" for n in names)
        print(f"{size:>5}^2 {r['particles']:10.0f} {1e3 * r['step']:8.1f} "
              f"{r['rate'] / 1e6:13.2f} {cells} {r['step_over_fft']:8.2f} "
              f"{r['step_over_velocity']:8.2f} {load:4.2f}-{os.getloadavg()[0]:4.2f}",
              flush=True)
        rows.append(r)
    if args.png:
        plot_scaling(rows, args.png, f"uniform inviscid step, {args.scheme}, {args.arch}, "
                                     f"{args.precision}")


if __name__ == "__main__":
    main()
