"""Work-precision scan of the elliptical vortex to t = 8 against Koumoutsakos 1997's targets.

Each row steps the built-in ``elliptical-vortex`` scene (inviscid MMZ ellipse) to
``--end`` with the overrides of the row (kernel, remeshing scheme, Runge-Kutta scheme,
Lagrangian CFL) and reports, from the diagnostics of every step: lambda(1.5), the local
maximum of lambda on 3 <= t <= 4.5, lambda(7), the largest change of the maximum
vorticity, the enstrophy loss at the end, the circulation change, the steps, the mean
particles and the stepping wall time (kernels compiled by a one-step warm-up of the same
scene first). The last column lists the targets the row misses (the issue's list:
lambda(1.5) in [1.0, 1.25], the local maximum in [1.25, 1.45], lambda(7) <= 1.1, peak
within 0.25%, enstrophy loss below 2%, circulation to 1e-12).

    python benchmarks/elliptical_defaults.py --h 0.01 \\
        --rows mp6,split,rk2,0.25 lambda64,split,rk2,0.25

A row is ``kernel,scheme,time-scheme,cfl``; ``--rows scene`` runs the scene's own
defaults. ``--folders DIR ...`` reports run folders instead (their diagnostics.csv,
e.g. of ``taichi-mr run elliptical-vortex --set time.end=8 --set
discretization.h=0.005``), with the stepping and the whole command's time from their
summary.json. Figures, never pass/fail. About 60 s a row at h = 0.01 and CFL 0.25 on
two idle cores, 3x that at h = 0.005.
"""

import argparse
import json
import time
from pathlib import Path

import numpy as np

from taichi_mr import Simulation, load_scene
from taichi_mr.diagnostics import local_maximum
from taichi_mr.io.diagnostics_file import read_diagnostics

TARGETS = (
    ("lambda(1.5)", lambda m: 1.0 <= m["lambda_1.5"] <= 1.25),
    ("local max", lambda m: 1.25 <= m["lambda_max"] <= 1.45),
    ("lambda(7)", lambda m: m["lambda_7"] <= 1.1),
    ("peak", lambda m: m["peak_change"] < 2.5e-3),
    ("enstrophy", lambda m: m["enstrophy_loss"] < 2e-2),
    ("circulation", lambda m: m["circulation_change"] < 1e-12),
)


def overrides_of(row: str, h: float, end: float) -> dict:
    """The scene overrides of a row ``kernel,scheme,time-scheme,cfl`` (or ``scene``)."""
    base = {"discretization.h": h, "time.end": end}
    if row == "scene":
        return base
    kernel, scheme, stepper, cfl = row.split(",")
    return {**base, "discretization.remesh_kernel": kernel,
            "discretization.remesh_scheme": scheme, "time.scheme": stepper,
            "time.lagrangian_cfl": float(cfl)}


def run(overrides: dict) -> dict:
    """Step the scene to its end, keeping the diagnostics of every step; the metrics."""
    with Simulation(load_scene("elliptical-vortex", overrides={**overrides,
                                                               "time.end": 1e-3})) as warm:
        warm.run()
    rows = []
    with Simulation(load_scene("elliptical-vortex", overrides=overrides)) as sim:
        end = sim.scene.get("time.end")
        rows.append({"time": sim.time, **sim.diagnostics(energy=False)})
        particle_steps = 0
        started = time.perf_counter()
        while sim.time < end:
            sim.step(until=end)
            particle_steps += sim.model.particle_count()
            rows.append({"time": sim.time, **sim.diagnostics(energy=False)})
        wall = time.perf_counter() - started
        steps = sim.step_count
    d = {key: np.array([r[key] for r in rows]) for key in ("time", *COLUMNS)}
    return metrics(d) | {"steps": steps, "mean_particles": particle_steps / max(steps, 1),
                         "wall": wall}


COLUMNS = ("aspect_ratio", "max_vorticity", "enstrophy", "circulation")


def metrics(d: dict) -> dict:
    """The benchmark's figures from the diagnostics columns ``d`` (arrays over time)."""
    t, lam = d["time"], d["aspect_ratio"]
    bump = local_maximum(t, lam, 3.0, 4.5) or (np.nan, np.nan)
    return {
        "lambda_1.5": float(np.interp(1.5, t, lam)),
        "lambda_max": bump[1], "lambda_max_time": bump[0],
        "lambda_7": float(np.interp(7.0, t, lam)) if t[-1] >= 7 else np.nan,
        "peak_change": float(np.abs(d["max_vorticity"] / d["max_vorticity"][0] - 1).max()),
        "enstrophy_loss": float(1 - d["enstrophy"][-1] / d["enstrophy"][0]),
        "circulation_change": float(np.abs(d["circulation"] / d["circulation"][0] - 1).max()),
    }


def folder_metrics(folder: Path) -> dict:
    """The figures of a run folder: its diagnostics.csv and summary.json."""
    d = read_diagnostics(folder / "diagnostics.csv")
    summary = json.loads((folder / "summary.json").read_text())
    return metrics(d) | {"steps": summary["steps"],
                         "mean_particles": summary["particle_steps"] / summary["steps"],
                         "wall": summary["wall_time"], "elapsed": summary["elapsed"]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--h", type=float, default=0.01)
    parser.add_argument("--end", type=float, default=8.0)
    parser.add_argument("--rows", nargs="+", default=["scene"])
    parser.add_argument("--folders", nargs="+", type=Path)
    args = parser.parse_args()
    if args.folders:
        runs = [(str(folder), lambda folder=folder: folder_metrics(folder))
                for folder in args.folders]
    else:
        print(f"elliptical vortex, h = {args.h}, t = 0 ... {args.end}")
        runs = [(row, lambda row=row: run(overrides_of(row, args.h, args.end)))
                for row in args.rows]
    print("| run | lambda(1.5) | local max (t) | lambda(7) | peak change | enstrophy loss | "
          "circulation | steps | mean particles | stepping (s) | misses |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for label, measure in runs:
        m = measure()
        misses = [name for name, holds in TARGETS if not holds(m)]
        wall = f"{m['wall']:.0f}" + (f" ({m['elapsed']:.0f} in all)" if "elapsed" in m else "")
        print(f"| {label} | {m['lambda_1.5']:.3f} | {m['lambda_max']:.3f} "
              f"({m['lambda_max_time']:.2f}) | {m['lambda_7']:.3f} | "
              f"{100 * m['peak_change']:.3f}% | {100 * m['enstrophy_loss']:.2f}% | "
              f"{m['circulation_change']:.1e} | {m['steps']} | {m['mean_particles']:,.0f} | "
              f"{wall} | {', '.join(misses) or 'none'} |", flush=True)


if __name__ == "__main__":
    main()
