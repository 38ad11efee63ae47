"""Two versions of taichi_mr stepped alternately in one process, stage by stage.

On a machine whose cores other processes share, wall times of separate runs differ by
tens of percent; stepping both versions in the same process, one step each in turn
from the same field, exposes them to the same load. The other version is a copy of
the package (e.g. from ``git worktree add /tmp/base <commit>``), imported under its
own name and sharing this checkout's backend module (Taichi is initialised once).

    python benchmarks/ab_step.py --other /tmp/base/taichi_mr [--sizes 256 512 1024]
                                 [--steps 6] [--scheme rk2]
    python benchmarks/ab_step.py --other /tmp/base/taichi_mr --scene elliptical-vortex-amr \
        --set discretization.h=0.02 --set multiresolution.levels=2 \
        --set discretization.block=8 --set multiresolution.refine_tolerance=5e-3 \
        --start 0.9 --steps 10

Prints, per size (or for the scene), min / median ms per step of each stage over the timed steps (after
two warm-up steps each), ``particle`` = step - fft - kernels, the load average, and
whether both fields agree to the bit afterwards (else their largest difference). The
other version's ``fft`` includes its FFT kernel precomputation if it books no
``kernels`` stage.
"""

import argparse
import importlib
import os
import sys
import tempfile
import time

import numpy as np

import taichi_mr as tm
from taichi_mr.scenes.loader import parse_override
from uniform_step import scene_for

NAMES = ["fft", "kernels", "p2m", "m2p", "push", "remesh", "support", "cfl"]


def import_other(package: str):
    """The package folder ``package`` as module ``taichi_mr_other`` (our backend)."""
    folder = tempfile.mkdtemp()
    os.symlink(os.path.abspath(package), os.path.join(folder, "taichi_mr_other"))
    sys.path.insert(0, folder)
    sys.modules["taichi_mr_other.backend"] = tm.backend
    return importlib.import_module("taichi_mr_other")


def timed_step(sim) -> dict:
    before = sim.timers.as_dict()
    start = time.perf_counter()
    sim.step()
    row = {"step": 1e3 * (time.perf_counter() - start)}
    row |= {k: 1e3 * (v - before.get(k, 0.0)) for k, v in sim.timers.as_dict().items()}
    row["particle"] = row["step"] - row.get("fft", 0.0) - row.get("kernels", 0.0)
    return row


def field_agreement(first, second) -> str:
    """'True' when both vorticity fields (a hierarchy's composite) agree to the bit,
    else their largest difference relative to the largest |omega| (or the differing
    supports); for either version's API (the views on ``sim.model`` or on ``sim``)."""
    (x, y, a), (x2, y2, b) = (view(sim)() for sim in (first, second))
    if a.shape != b.shape or np.ravel(x)[0] != np.ravel(x2)[0] or np.ravel(y)[0] != np.ravel(y2)[0]:
        return f"False (boxes {a.shape} and {b.shape})"
    if np.array_equal(a, b):
        return "True"
    return f"False (max difference {np.abs(a - b).max() / np.abs(a).max():.1e} of max |omega|)"


def view(sim):
    """The composite vorticity (nested levels) or the lattice vorticity of ``sim``."""
    model = getattr(sim, "model", sim)
    return model.composite if hasattr(model, "composite") else model.lattice_vorticity


def compare(modules: dict, label: str, scene_of, steps: int, start: float = 0.0) -> dict:
    """Step the versions in turn on the scene ``scene_of(module)`` (run to ``start``
    first); returns the simulations, which the caller keeps open: both versions share
    one pool of lattice trees, and a closed tree of one version would be handed to the
    other at the next size."""
    sims = {name: module.Simulation(scene_of(module)) for name, module in modules.items()}
    for sim in sims.values():
        sim.run(start)
        for _ in range(2):
            sim.step()
    rows = {name: [] for name in sims}
    load = os.getloadavg()[0]
    for n in range(steps):
        for name in (list(sims) if n % 2 == 0 else list(sims)[::-1]):
            rows[name].append(timed_step(sims[name]))
    print(f"{label}, {steps} steps each, load {load:.2f}-{os.getloadavg()[0]:.2f}; "
          f"ms per step, min/median; same fields: {field_agreement(*sims.values())}")
    stages = {k for runs in rows.values() for r in runs for k in r} - {"particle", "step"}
    columns = NAMES + sorted(stages - set(NAMES)) + ["particle", "step"]
    print(f"{'':>6} " + " ".join(f"{k:>13}" for k in columns))
    for name, runs in rows.items():
        cells = [f"{min(r.get(k, 0) for r in runs):6.1f}/"
                 f"{np.median([r.get(k, 0) for r in runs]):6.1f}" for k in columns]
        print(f"{name:>6} " + " ".join(f"{c:>13}" for c in cells), flush=True)
    return sims


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--other", required=True, help="folder of the other taichi_mr")
    parser.add_argument("--sizes", type=int, nargs="+", default=[256, 512, 1024])
    parser.add_argument("--steps", type=int, default=6)
    parser.add_argument("--scheme", default="rk2")
    parser.add_argument("--scene", help="a scene (built-in name or TOML) instead of sizes")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="scene overrides for --scene (values parsed as in the CLI)")
    parser.add_argument("--start", type=float, default=0.0,
                        help="with --scene, the time both run to before the timed steps")
    args = parser.parse_args()
    tm.backend.init()
    modules = {"other": import_other(args.other), "this": tm}
    kept = []
    if args.scene:
        overrides = dict(parse_override(item) for item in args.set)
        kept.append(compare(modules, f"{args.scene} from t = {args.start:g}",
                            lambda module: module.load_scene(args.scene, overrides),
                            args.steps, args.start))
        return
    for size in args.sizes:
        kept.append(compare(modules, f"{size}^2", lambda module: scene_for(size, args.scheme),
                            args.steps))


if __name__ == "__main__":
    main()
