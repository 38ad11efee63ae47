"""Drag of the impulsively started cylinder at Re = 550 against Koumoutsakos & Leonard 1995.

Each row steps the built-in ``cylinder-re550`` scene (D = 1, U = 1, T = U t / R = 2 t)
at the row's spacing D / h and Lagrangian CFL number to T = ``--end`` (after a
one-step warm-up that compiles the kernels), keeping the force of every step, and
reports the drag coefficient by the penalization at T = 1, 2, 3, 5 with its error
against the published curve (interpolated between the steps that bracket each T), the
largest relative gap between the penalization and impulse estimates over T >= 1, the
steps, the mean particles, the stepping wall time and the particle-steps per second.

    python benchmarks/cylinder_drag.py --rows 128,0.025 64,0.05 --plot drag.png

``--reynolds`` runs the same scene at another Reynolds number (nu = 1 / Re); its
drag is then printed at the same T without a published value to compare with.

A row is ``D/h,cfl`` (one uniform level) or ``D/h,cfl,levels,tolerance`` (nested
levels whose finest has D / h, refined where the detail exceeds ``tolerance``, coarsened
below a quarter of it, level 0 as wide as the scene's lattice); ``scene`` runs the
scene's defaults (D / h = 128, CFL 0.025).
The column "against row 1" is the largest |Cd - Cd_1| over 1 <= T <= end, relative
to the largest Cd_1 there, with Cd_1 the first row's drag (interpolated at each row's
times).
``--outflow X ...`` runs each row once per downstream edge X of an outflow window
``domain.window_x = [-2, X]`` (``none``: no window), to measure what the window
changes.
``--folders DIR ...`` reports run folders instead (their diagnostics.csv, e.g. of
``taichi-mr run cylinder-re550``, with the stepping time from their summary.json).
Figures, never pass/fail. The defaults take about 4 minutes on two idle cores.
"""

import argparse
import json
from pathlib import Path

import numpy as np

from taichi_mr import Simulation, load_scene
from taichi_mr.bodies.references import KOUMOUTSAKOS_LEONARD_RE550, relative_errors
from taichi_mr.io.diagnostics_file import read_diagnostics
from taichi_mr.simulation import Callback
from taichi_mr.studies.study import history_error


def overrides_of(row: str, end: float) -> dict:
    """The scene overrides of a row ``D/h,cfl[,levels,tolerance]`` (or ``scene``) run
    to T = end."""
    base = {"time.end": end / 2, "output.diagnostics_every": 1}
    if row == "scene":
        return base
    spacings, cfl, *nested = row.split(",")
    levels = int(nested[0]) if nested else 1
    base |= {"discretization.h": 2 ** (levels - 1) / float(spacings),
             "time.lagrangian_cfl": float(cfl)}
    if nested:
        tolerance = float(nested[1])
        base |= {"multiresolution.mode": "amr", "multiresolution.levels": levels,
                 # the scene's physical extent: level 0's index range 2^(levels-1) shorter
                 "domain.capacity": CAPACITY // 2 ** (levels - 1),
                 "multiresolution.refine_tolerance": tolerance,
                 "multiresolution.coarsen_tolerance": tolerance / 4}
    return base


def window_of(edge: str) -> dict:
    """The overrides of an outflow window from x = -2 to ``edge`` (none: no window)."""
    return {} if edge == "none" else {"domain.window_x": [-2.0, float(edge)]}


def drag_history_error(d: dict, reference: dict) -> float:
    """max |Cd - Cd_ref| over 1 <= T <= the end of both, relative to max Cd_ref there
    (Cd_ref interpolated at the times of ``d``), as the cylinder study measures it."""
    return history_error(list(zip(d["time"], d["drag_coefficient"])),
                         list(zip(reference["time"], reference["drag_coefficient"])),
                         start=0.5, relative=True)


CAPACITY = load_scene("cylinder-re550").get("domain.capacity")
COLUMNS = ("time", "drag_coefficient", "drag_coefficient_impulse")


def run(overrides: dict) -> dict:
    """The drag history of one row and its cost."""
    with Simulation(load_scene("cylinder-re550", {**overrides, "time.end": 1e-3})) as warm:
        warm.run()
    rows = []
    with Simulation(load_scene("cylinder-re550", overrides)) as sim:
        sim.run(callbacks=[Callback(lambda s: rows.append(s.diagnostics(energy=False)))])
        wall, steps, particle_steps = sim.wall_time, sim.step_count, sim.particle_steps
    d = {key: np.array([r[key] for r in rows]) for key in COLUMNS}
    return metrics(d) | {"steps": steps, "mean_particles": particle_steps / steps,
                         "wall": wall}


def folder_metrics(folder: Path) -> dict:
    """The figures of a run folder: its diagnostics.csv (the rows after step 0) and
    summary.json."""
    columns = read_diagnostics(folder / "diagnostics.csv")
    d = {key: columns[key][columns["step"] > 0] for key in COLUMNS}
    summary = json.loads((folder / "summary.json").read_text())
    return metrics(d) | {"steps": summary["steps"],
                         "mean_particles": summary["particle_steps"] / summary["steps"],
                         "wall": summary["wall_time"]}


def metrics(d: dict) -> dict:
    """The drag at the published times (its errors against them), and the estimates'
    largest gap."""
    late = 2 * d["time"] >= 1
    gap = np.abs(d["drag_coefficient_impulse"][late] / d["drag_coefficient"][late] - 1)
    return {"history": d, "gap": float(gap.max()) if late.any() else np.nan,
            "errors": relative_errors(d["time"], d["drag_coefficient"],
                                      KOUMOUTSAKOS_LEONARD_RE550),
            "drag": relative_errors(d["time"], d["drag_coefficient"],
                                    dict.fromkeys(KOUMOUTSAKOS_LEONARD_RE550, 1.0))}


def plot(results: dict, path: str, reynolds: float) -> None:
    """The drag histories of the rows (penalization solid, impulse dashed), with the
    published values at Re = 550."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    for k, (label, m) in enumerate(results.items()):
        d = m["history"]
        ax.plot(2 * d["time"], d["drag_coefficient"], color=f"C{k}", lw=1.0, label=label)
        ax.plot(2 * d["time"], d["drag_coefficient_impulse"], "--", color=f"C{k}", lw=1.0)
    if reynolds == 550:
        T, cd = zip(*KOUMOUTSAKOS_LEONARD_RE550.items())
        ax.plot(T, cd, "ko", label="Koumoutsakos & Leonard 1995")
    ax.plot([], [], "k--", lw=1.0, label="impulse estimate (dashed)")
    ax.set(xlabel="T = U t / R", ylabel="drag coefficient", ylim=(0.6, 1.6),
           title=f"Impulsively started cylinder, Re = {reynolds:g} (rows: D/h, Lagrangian CFL)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rows", nargs="+", default=["scene"])
    parser.add_argument("--end", type=float, default=5.0, help="final T = U t / R")
    parser.add_argument("--plot", help="write the drag histories to this PNG")
    parser.add_argument("--reynolds", type=float, default=550.0)
    parser.add_argument("--outflow", nargs="+", default=["none"],
                        help="downstream edges of an outflow window (none: no window)")
    parser.add_argument("--folders", nargs="+", type=Path)
    args = parser.parse_args()
    if args.folders:
        runs = [(str(folder), lambda folder=folder: folder_metrics(folder))
                for folder in args.folders]
    else:
        viscosity = {} if args.reynolds == 550 else {"flow.viscosity": 1 / args.reynolds}
        runs = [(row + ("" if edge == "none" else f", window x <= {edge}"),
                 lambda row=row, edge=edge: run(overrides_of(row, args.end) | viscosity
                                                | window_of(edge)))
                for row in args.rows for edge in args.outflow]
    times = list(KOUMOUTSAKOS_LEONARD_RE550)
    error = " (error)" if args.reynolds == 550 else ""
    print("| run | " + " | ".join(f"Cd(T={t:g}){error}" for t in times)
          + " | estimates' gap, T >= 1 | against row 1 | steps | mean particles | "
          "stepping (s) | particle-steps/s |")
    print("|---" * (len(times) + 7) + "|")
    results = {}
    for row, measure in runs:
        m = results[row] = measure()
        cells = [f"{1 + m['drag'][t]:.3f}" + (f" ({100 * e:+.1f}%)"
                                              if args.reynolds == 550 else "")
                 for t, e in m["errors"].items()]
        first = next(iter(results.values()))["history"]
        print(f"| {row} | " + " | ".join(cells) + f" | {100 * m['gap']:.2f}% | "
              f"{100 * drag_history_error(m['history'], first):.2f}% | "
              f"{m['steps']} | {m['mean_particles']:,.0f} | {m['wall']:.0f} | "
              f"{m['steps'] * m['mean_particles'] / m['wall']:.3g} |", flush=True)
    if args.plot:
        plot(results, args.plot, args.reynolds)


if __name__ == "__main__":
    main()
