"""The benchmark table of every kind of step: particle-steps per second, stages, bytes
and the memory bandwidth the particle work achieves.

    python benchmarks/step_table.py [--cases uniform-256 uniform-512 ... ] [--steps 6]
        [--arch cpu|gpu] [--precision f64|f32]

Cases (default: all but uniform-2048, about 4 minutes on two cores):

- ``uniform-<n>``: the inviscid unbounded elliptical vortex with about n^2 particles
  (as ``benchmarks/uniform_step.py``), n = 256, 512, 1024, 2048;
- ``periodic``: inviscid Taylor-Green vortices on a periodic 512^2 lattice (the
  viscous scene's explicit PSE takes 37 sub-steps a step there: ``viscous`` times PSE);
- ``viscous``: the unbounded Lamb-Oseen vortex at h = 0.01 (PSE every step);
- ``amr``: ``elliptical-vortex-amr`` on two levels (h0 = 0.02, blocks of 8, refine
  tolerance 5e-3, the configuration of docs/amr.md), timed from t = 0.9;
- ``mapped``: ``lamb-oseen-mapped`` with the FMM velocity (its step is one stage).

Each case is warmed up (two steps, compilation excluded, or run to its start time),
then ``--steps`` steps are timed with the simulation's stage timers. Columns:
particles (particle-steps / steps), ms per step, million particle-steps per second,
the velocity solves (p2m + FFT kernels + fft + m2p + Schwarz), the step over them,
push, remesh, support (update and release), diffusion, inter-level synchronisation and
adaptation (ms per step), state bytes per particle (the fields placed in a level's
blocks, :meth:`LevelStorage.node_bytes`), and the effective bandwidth of the particle
work (everything but the velocity solves): the compulsory traffic of a particle-step
(vorticity read and written, displacement written and read, one stage velocity
written and read per Runge-Kutta stage, the remesh's dense box written and read, and when
viscous one PSE rate per stage) over the particle time, also as a fraction of the
copy bandwidth that a parallel Taichi copy of 2 x 256 MiB reaches in the same run.
The mapped level keeps its state in NumPy arrays: no bytes or bandwidth.
"""

import argparse
import os
import time

import numpy as np
import taichi as ti

import taichi_mr as tm
from taichi_mr.models.mapped import MappedModel
from uniform_step import device_name, scene_for

VELOCITY = ("p2m", "kernels", "fft", "m2p", "schwarz")
COLUMNS = ("push", "remesh", "support", "diffusion", "synchronize", "adapt")
AMR = {"discretization.h": 0.02, "multiresolution.levels": 2, "discretization.block": 8,
       "multiresolution.refine_tolerance": 5e-3}
UNIFORM_SIZES = (256, 512, 1024, 2048)


def case_scene(name: str, arch: str, precision: str):
    """(scene, start time) of a case."""
    backend = {"backend.arch": arch, "backend.precision": precision}
    if name.startswith("uniform-"):
        scene = scene_for(int(name.split("-")[1]), "rk2", arch, precision)
        return scene, None
    if name == "periodic":
        return tm.load_scene("taylor-green", {**backend, "flow.viscosity": 0.0,
                                              "discretization.h": 2 * np.pi / 512}), None
    if name == "viscous":
        return tm.load_scene("lamb-oseen", {**backend, "discretization.h": 0.01}), None
    if name == "amr":
        return tm.load_scene("elliptical-vortex-amr", {**backend, **AMR}), 0.9
    if name == "mapped":
        return tm.load_scene("lamb-oseen-mapped", {**backend,
                                                   "velocity.solver": "fmm"}), None
    raise SystemExit(f"unknown case {name!r}; known: {', '.join(all_cases())}")


def all_cases() -> list:
    return [f"uniform-{n}" for n in UNIFORM_SIZES] + ["periodic", "viscous", "amr",
                                                      "mapped"]


def copy_bandwidth(precision: str) -> float:
    """Bytes per second of a parallel Taichi copy (read + write) of 256 MiB arrays,
    best of five."""
    dtype = ti.f64 if precision == "f64" else ti.f32
    n = (256 << 20) // (8 if precision == "f64" else 4)
    source, target = ti.ndarray(dtype, n), ti.ndarray(dtype, n)

    @ti.kernel
    def copy(a: ti.types.ndarray(), b: ti.types.ndarray()):
        for i in a:
            b[i] = a[i]

    copy(source, target)
    best = np.inf
    for _ in range(5):
        start = time.perf_counter()
        copy(source, target)
        ti.sync()
        best = min(best, time.perf_counter() - start)
    return 2 * (256 << 20) / best


def lattice_state(sim) -> bool:
    """Whether the particles' state lives in sparse level fields (not the mapped
    level's NumPy arrays, mirrored into a level for exports only)."""
    return not isinstance(sim.model, MappedModel)


def compulsory_bytes(sim, real: int) -> float | None:
    """Bytes a particle-step must move at least (see the module docstring)."""
    if not lattice_state(sim):
        return None
    stages = sim.model.scheme.stages
    reals = 2 + 4 + 4 * stages + 2
    if sim.scene.get("flow.viscosity") > 0:
        reals += 2 * stages
    return reals * real


def state_bytes(sim) -> int | None:
    if not lattice_state(sim):
        return None
    levels = getattr(sim, "hierarchy", None)
    level = levels.levels[0] if levels is not None else getattr(sim, "level", None)
    storage = getattr(level, "storage", None)
    return storage.node_bytes() if storage is not None else None


def measure(name: str, steps: int, arch: str, precision: str) -> dict:
    scene, start = case_scene(name, arch, precision)
    with tm.Simulation(scene) as sim:
        if start is not None:
            sim.run(start)
        for _ in range(2):
            sim.step()
        sim.timers.reset()
        before = sim.particle_steps
        began = time.perf_counter()
        for _ in range(steps):
            sim.step()
        wall = (time.perf_counter() - began) / steps
        seconds = sim.timers.as_dict()
        row = {k: seconds.get(k, 0.0) / steps for k in (*VELOCITY, *COLUMNS)}
        row.update(case=name, step=wall, particles=(sim.particle_steps - before) / steps,
                   real=8 if precision == "f64" else 4, state=state_bytes(sim),
                   traffic=compulsory_bytes(sim, 8 if precision == "f64" else 4))
    row["velocity"] = sum(row[k] for k in VELOCITY)
    return row


def print_table(rows: list, bandwidth: float) -> None:
    head = ["case", "particles", "ms/step", "M p-steps/s", "velocity", "step/vel",
            *COLUMNS, "B/particle", "B/p-step", "GB/s", "of copy"]
    print("| " + " | ".join(head) + " |")
    print("|" + "---|" * len(head))
    for r in rows:
        particle = r["step"] - r["velocity"]
        rate = r["particles"] / r["step"]
        timed = r["velocity"] > 0           # the mapped step times no velocity stage
        cells = [r["case"], f"{r['particles']:,.0f}", f"{1e3 * r['step']:.1f}",
                 f"{rate / 1e6:.2f}", f"{1e3 * r['velocity']:.1f}" if timed else "n/a",
                 f"{r['step'] / r['velocity']:.2f}" if timed else "n/a",
                 *(f"{1e3 * r[k]:.1f}" for k in COLUMNS)]
        if r["traffic"] is None or r["state"] is None:
            cells += ["n/a"] * 4
        else:
            achieved = r["traffic"] * r["particles"] / particle
            cells += [f"{r['state']}", f"{r['traffic']}", f"{achieved / 1e9:.2f}",
                      f"{achieved / bandwidth:.0%}"]
        print("| " + " | ".join(cells) + " |", flush=True)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", nargs="+", default=[c for c in all_cases()
                                                        if c != "uniform-2048"])
    parser.add_argument("--steps", type=int, default=6)
    parser.add_argument("--arch", choices=tm.backend.ARCHS, default="cpu")
    parser.add_argument("--precision", choices=tm.backend.PRECISIONS, default="f64")
    args = parser.parse_args()
    for name in args.cases:
        case_scene(name, args.arch, args.precision)      # refuse unknown names first
    tm.backend.init(args.arch, args.precision)
    bandwidth = copy_bandwidth(args.precision)
    load = os.getloadavg()[0]
    rows = [measure(name, args.steps, args.arch, args.precision) for name in args.cases]
    print(f"{device_name(args.arch)}, {tm.backend.settings().threads} threads, "
          f"{args.precision}; copy bandwidth {bandwidth / 1e9:.2f} GB/s; load "
          f"{load:.2f}-{os.getloadavg()[0]:.2f}; {args.steps} timed steps a case\n")
    print_table(rows, bandwidth)


if __name__ == "__main__":
    main()
