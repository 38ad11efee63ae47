"""The cylinder's wake at Re = 40 (steady) and Re = 100 (shedding) against published values.

Reports run folders of ``taichi-mr run cylinder-re40`` or ``cylinder-re100`` (or of
the same scenes with overrides): per folder the Reynolds number, the steady drag and
the recirculation length (``summary.json``'s ``wake``) or the Strouhal number, mean
drag and r.m.s. lift (its ``shedding``, recomputed from ``diagnostics.csv``), each
with its distance to the published range, then the steps, mean particles and
stepping wall time of the run.

    python benchmarks/cylinder_wake.py --folders runs/re40 runs/re40-nested
    python benchmarks/cylinder_wake.py --folders runs/re40 --resume-steps 100

``--resume-steps N`` also times N steps resumed from each folder's checkpoint, one
folder after the other in this process (after the steps that compile the kernels),
and prints the particle-steps per second of each: a cost per particle measured on
the run's late state with nothing else stepping. Figures, never pass/fail.
"""

import argparse
import json
import time
from pathlib import Path

from taichi_mr import Simulation
from taichi_mr.bodies.statistics import shedding_statistics
from taichi_mr.io.diagnostics_file import read_diagnostics

#: Published ranges (docs/bodies.md): Re = 40, Dennis & Chang 1970, Fornberg 1980,
#: Coutanceau & Bouard 1977; Re = 100, Park, Kwon & Choi 1998, Henderson 1995,
#: Williamson 1996 (St and mean drag within 2% and 3% of these, r.m.s. lift 10%).
STEADY = {"steady_drag_coefficient": (1.50, 1.58), "recirculation_length": (2.13, 2.35)}
SHEDDING = {"strouhal_number": 0.165, "mean_drag_coefficient": 1.34,
            "rms_lift_coefficient": 0.23}


def outside(value, low, high) -> str:
    """The value with its distance beyond [low, high] (relative to the nearer end)."""
    if value is None:
        return "-"
    if low <= value <= high:
        return f"{value:.4g} (in range)"
    end = low if value < low else high
    return f"{value:.4g} ({100 * (value / end - 1):+.1f}%)"


def report(folder: Path) -> str:
    """The table row of one run folder."""
    summary = json.loads((folder / "summary.json").read_text())
    d = read_diagnostics(folder / "diagnostics.csv")
    wake = next(iter(summary["wake"].values()))
    shedding = shedding_statistics(d["time"], d["drag_coefficient"],
                                   d["lift_coefficient"], 1.0, 1.0)
    if shedding is not None:
        cells = [f"{shedding[k]:.4g} ({100 * (shedding[k] / v - 1):+.1f}%)"
                 for k, v in SHEDDING.items()] + [f"{shedding['periods']}"]
    else:
        cells = [outside(wake[k], *STEADY[k]) for k in STEADY] \
            + [f"{wake['drag_change_per_unit_time']:.1e}", "-"]
    return (f"| {folder} | {summary['time']:g} | " + " | ".join(cells)
            + f" | {summary['steps']} | {summary['particle_steps'] / summary['steps']:,.0f} |"
            f" {summary['wall_time']:.0f} |")


def resumed_cost(folder: Path, steps: int) -> tuple:
    """(particle-steps per second, mean particles) of ``steps`` steps resumed from the
    folder's checkpoint, after compiling steps: one, or on nested levels as many as
    reach the next adaptation (its transfers compile there)."""
    with Simulation.from_checkpoint(folder / "checkpoint.h5") as sim:
        for _ in range(getattr(sim.model, "adapt_every", 1)):
            sim.step()
        particle_steps, started = sim.particle_steps, time.perf_counter()
        for _ in range(steps):
            sim.step()
        wall = time.perf_counter() - started
        done = sim.particle_steps - particle_steps
    return done / wall, done / steps


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--folders", nargs="+", type=Path, required=True)
    parser.add_argument("--resume-steps", type=int, default=0)
    args = parser.parse_args()
    print("| run | t | steady Cd or St | recirculation length or mean Cd | "
          "drag change per unit time or r.m.s. lift | periods | steps | mean particles | "
          "stepping (s) |")
    print("|---" * 9 + "|")
    for folder in args.folders:
        print(report(folder), flush=True)
    if args.resume_steps:
        print(f"\n| run | particle-steps/s over {args.resume_steps} resumed steps | "
              "mean particles |")
        print("|---|---|---|")
        for folder in args.folders:
            rate, particles = resumed_cost(folder, args.resume_steps)
            print(f"| {folder} | {rate:.3g} | {particles:,.0f} |", flush=True)


if __name__ == "__main__":
    main()
