"""Work-precision of the elliptical vortex at t = 1.5: uniform, AMR and AGM runs.

Every run steps the inviscid elliptical vortex (MMZ profile, M'6 remeshing,
Lagrangian CFL ``--cfl``) to ``--end``; its vorticity is sampled at every other node
of a reference (uniform, spacing ``--reference-h``, half the CFL) and compared with
it, relative to the reference's max |omega|, in the max norm and in L2. Each row gives
the mean particles per step, the stepping wall time (kernels compiled by a short
warm-up run first) and the errors; ``--csv`` writes the rows and ``--png`` plots error
against particles and against wall time, one curve per method.

    python benchmarks/elliptical_work_precision.py --csv out.csv --png out.png

runs the default ladder (uniform h = 0.04, 0.03, 0.02; AGM h = 0.04, 0.03, 0.025 with
the settings of the scene elliptical-vortex-agm; AMR h = 0.04 on 2 levels), the table
of docs/agm.md, in about 20 minutes on 2 busy cores (the AGM runs take most of it).
"""

import argparse
import ast
import csv
from pathlib import Path

import numpy as np

from amr_elliptical import reference_samples, run        # the same warm-up and timed run
from taichi_mr.io.figures import save_vorticity_png

COMMON = {"discretization.remesh_kernel": "mp6"}
AGM = {"multiresolution.mode": "agm", "multiresolution.map.half_widths": [2.4, 2.4],
       "multiresolution.agm.smoothing": 4, "velocity.solver": "auto",
       "velocity.accuracy": 1e-6}
AMR = {"multiresolution.mode": "amr", "multiresolution.levels": 2,
       "multiresolution.refine_tolerance": 5e-3, "multiresolution.coarsen_tolerance": 1.25e-3,
       "multiresolution.buffer": 2, "discretization.block": 8}


def ladder(args) -> list:
    """(method, label, overrides) of every run asked for."""
    rows = [("uniform", f"uniform h = {h:g}", {"discretization.h": h})
            for h in args.uniform]
    rows += [("agm", f"agm h = {h:g}, alpha {alpha:g}",
              {**AGM, "discretization.h": h, "multiresolution.agm.alpha": alpha,
               **dict(args.agm_set)})
             for h in args.agm for alpha in args.alpha]
    rows += [("amr", f"amr h = {h:g}, 2 levels", {**AMR, "discretization.h": h})
             for h in args.amr]
    return rows


def save_figures(sim, folder: Path, stem: str) -> None:
    """The run's vorticity at the end, whole and a close-up of the upper right quadrant
    (AMR level boundaries or the mapped particle lattice drawn over it)."""
    folder.mkdir(parents=True, exist_ok=True)
    save_vorticity_png(sim, folder / f"{stem}.png")
    save_vorticity_png(sim, folder / f"{stem}-closeup.png", window=((0.0, 2.0), (0.0, 2.0)),
                       title=f"{stem}, t = {sim.time:.3g}, close-up")


def plot(rows, path: str) -> None:
    """Max-norm error against mean particles and against wall time, per method."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, 2, figsize=(10, 4), constrained_layout=True)
    for method in sorted({r["method"] for r in rows}):
        mine = [r for r in rows if r["method"] == method]
        for ax, key in zip(axes, ("particles", "wall_s")):
            ax.loglog([r[key] for r in mine], [r["max_error"] for r in mine], "o-",
                      label=method)
    axes[0].set_xlabel("mean particles per step")
    axes[1].set_xlabel("stepping wall time (s)")
    for ax in axes:
        ax.set_ylabel("max |omega - omega_ref| / max omega_ref")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend()
    fig.suptitle("elliptical vortex, t = 1.5: error against work")
    fig.savefig(path, dpi=120)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    floats = lambda text: [float(v) for v in text.split(",") if v]  # noqa: E731
    setting = lambda text: (text.split("=")[0], ast.literal_eval(text.split("=")[1]))  # noqa: E731
    parser.add_argument("--uniform", type=floats, default=floats("0.04,0.03,0.02"))
    parser.add_argument("--agm", type=floats, default=floats("0.04,0.03,0.025"))
    parser.add_argument("--amr", type=floats, default=floats("0.04"))
    parser.add_argument("--alpha", type=floats, default=floats("1"),
                        help="AGM monitor scales (one AGM run per h and alpha)")
    parser.add_argument("--agm-set", action="append", default=[], type=setting,
                        metavar="KEY=VALUE", help="a scene override of the AGM runs")
    parser.add_argument("--reference-h", type=float, default=0.01)
    parser.add_argument("--cfl", type=float, default=0.1)
    parser.add_argument("--end", type=float, default=1.5)
    parser.add_argument("--csv")
    parser.add_argument("--png")
    parser.add_argument("--figures", help="folder for each run's vorticity PNGs at the end")
    args = parser.parse_args()
    common = {**COMMON, "time.lagrangian_cfl": args.cfl}
    points, wanted, ref_seconds = reference_samples(common, args.reference_h,
                                                    args.cfl / 2, args.end)
    print(f"elliptical vortex to t = {args.end:g}, M'6, CFL {args.cfl:g}; reference "
          f"h = {args.reference_h:g} ({ref_seconds:.0f} s)")
    print(f"{'run':30s} {'wall s':>7s} {'steps':>5s} {'particles':>9s} {'max err':>9s} "
          f"{'L2 err':>9s} {'lambda':>7s} {'reinit':>6s}", flush=True)
    rows = []
    for method, label, overrides in ladder(args):
        sim, seconds = run({**common, **overrides}, args.end)
        got = sim.vorticity_at(points)
        d = sim.diagnostics()
        row = {"method": method, "run": label, "h": overrides["discretization.h"],
               "wall_s": seconds, "steps": sim.step_count,
               "particles": sim.particle_steps / max(sim.step_count, 1),
               "max_error": float(np.abs(got - wanted).max() / np.abs(wanted).max()),
               "l2_error": float(np.sqrt(((got - wanted) ** 2).sum() / (wanted**2).sum())),
               "aspect_ratio": d["aspect_ratio"],
               "reinitialisations": d.get("map_reinitialisations", 0)}
        if args.figures:
            save_figures(sim, Path(args.figures), f"{method}-h{row['h']:g}")
        sim.close()
        rows.append(row)
        print(f"{label:30s} {seconds:7.1f} {row['steps']:5d} {row['particles']:9.0f} "
              f"{row['max_error']:9.3e} {row['l2_error']:9.3e} {row['aspect_ratio']:7.4f} "
              f"{row['reinitialisations']:6d}", flush=True)
    if args.csv:
        with open(args.csv, "w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=list(rows[0]))
            writer.writeheader()
            writer.writerows(rows)
    if args.png:
        plot(rows, args.png)


if __name__ == "__main__":
    main()
