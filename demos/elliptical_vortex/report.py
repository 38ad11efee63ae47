"""Turn the run folders of the elliptical vortex benchmark into figures and tables.

Physics and scaling: see ``run.py``. The diagnostics are those of Koumoutsakos (1997),
from the vorticity moments about the centroid (``taichi_mr.diagnostics``): the
effective aspect ratio lambda(t), the effective viscosity nu_eff and Reynolds number
Re_eff = Gamma / nu_eff, the maximum vorticity, the enstrophy, the circulation, the
linear impulse and the most negative vorticity relative to the maximum. Every run
of a method is compared at t = 1.5 with that method's reference case (``cases.py``)
on the reference's lattice nodes.

Command (from the repository root, after ``run.py``)::

    .venv/bin/python demos/elliptical_vortex/report.py [--root runs/elliptical-vortex]

writes into ``docs/benchmarks/elliptical-vortex/`` (``--out``): ``results.csv`` (one
row per run), ``results.md`` (one table per method), ``lambda.png`` (to t = 8;
``lambda-long.png`` for runs past it),
``conservation.png``, ``initial.png``, ``vorticity.png`` and, when an AMR or AGM run
is there, ``amr-closeup.png`` / ``agm-closeup.png`` (its filament region at t = 1.5
with the level boundaries / the mapped particle lattice). A fluidsim cross-check CSV (``crosscheck_fluidsim.py``) in the output
folder is drawn and compared too. AMR and AGM runs are compared with the uniform reference
(their method has none of its own), from their checkpoint at t = 1.5 (an AGM run at
every other reference node). Expected run
time: about 1 minute (most of it reading the h = 0.005 exports and compiling the
AMR kernels).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import re
from pathlib import Path

import meshio
import numpy as np

import taichi_mr as tm
from taichi_mr.diagnostics import effective_reynolds_number, local_maximum
from taichi_mr.io.diagnostics_file import read_diagnostics

# Published behaviour (Koumoutsakos 1997, read from its figures; DESIGN.md section 3)
LANDMARKS = [(1.5, 1.1, "~1.1 by t = 1.5"), (3.75, 1.34, "local max ~1.34, t = 3.5-4"),
             (7.0, 1.02, "~1.02 by t = 7")]
QUARTIC_LEVEL = 1.42
FLUIDSIM_CSV = "fluidsim-512.csv"
FLUIDSIM_PUBLISHED = {0.5: 1.776, 1.0: 1.317}     # fluidsim 512^2, 4 pi box (DESIGN.md)
SPLIT_TIME = 1.5                                   # cases.SPLIT_TIME
SPLIT_CHECKPOINT = "checkpoint-split.h5"          # run.SPLIT_CHECKPOINT
# the close-up of the AMR run at t = 1.5 (x0, x1, y0, y1): the outer filament where it
# leaves the finest level of the built-in hierarchy (amr-mp6-l3-h0.01)
CLOSEUP = (0.3, 2.0, -1.9, -0.2)
OVERVIEW = 4.4            # half width of the AMR overview (level 1 reaches |y| = 4.2)


def field_snapshots(folder: Path, stem: str = "fields") -> list:
    """(time, points (n, 2), vorticity (n,)) of every field export of a run folder,
    in time order (the folder's fields.xdmf, fields-2.xdmf, ...; ``stem`` names
    another grid, e.g. an AMR level's ``fields_level_1``)."""
    series = sorted([*folder.glob(f"{stem}.xdmf"), *folder.glob(f"{stem}-*.xdmf")],
                    key=lambda p: int(p.stem.partition("-")[2] or 1))
    snapshots = []
    for path in series:
        with meshio.xdmf.TimeSeriesReader(str(path)) as reader:
            points, _ = reader.read_points_cells()
            for k in range(reader.num_steps):
                t, data, _ = reader.read_data(k)
                snapshots.append((float(t), points[:, :2], data["vorticity"]))
    return snapshots


def snapshot_at(snapshots: list, t: float):
    """The export nearest to time t."""
    return min(snapshots, key=lambda s: abs(s[0] - t))


def _on_lattice(points, values, h):
    """A dict from integer node indices (x / h, y / h) to vorticity."""
    index = np.rint(points / h).astype(np.int64)
    return dict(zip(map(tuple, index), values))


def error_against(snapshot, h, reference, h_ref) -> dict:
    """L2 (relative) and max (relative to max |omega_ref|) difference of two fields at
    the same time, on the nodes of the coarser lattice (its nodes are nodes of the
    finer one: both lattices are centred on the origin, h / h_ref is a whole number)."""
    ratio = round(h / h_ref)
    if abs(ratio * h_ref - h) > 1e-9 * h:
        raise ValueError(f"h = {h:g} is not a multiple of the reference's {h_ref:g}")
    fine = _on_lattice(reference[1], reference[2], h_ref)
    coarse = _on_lattice(snapshot[1], snapshot[2], h)
    keys = set(coarse) | {(i // ratio, j // ratio) for (i, j) in fine
                          if i % ratio == 0 and j % ratio == 0}
    a = np.array([coarse.get(k, 0.0) for k in keys])
    b = np.array([fine.get((k[0] * ratio, k[1] * ratio), 0.0) for k in keys])
    return {"error_l2": float(np.linalg.norm(a - b) / np.linalg.norm(b)),
            "error_max": float(np.abs(a - b).max() / np.abs(b).max())}


def load_run(folder: Path) -> dict:
    """A run folder's case record, summary, diagnostics and scene; ``h`` is the
    finest spacing (of the finest level for AMR)."""
    import tomllib

    record = json.loads((folder / "benchmark.json").read_text())
    summary = json.loads((folder / "summary.json").read_text())
    scene = tomllib.loads((folder / "scene.toml").read_text())
    mode = scene.get("multiresolution", {}).get("mode", "uniform")
    levels = scene["multiresolution"].get("levels", 1) if mode == "amr" else 1
    return {"folder": folder, "record": record, "summary": summary, "scene": scene,
            "diagnostics": read_diagnostics(folder / "diagnostics.csv"), "levels": levels,
            "mode": mode, "h": scene["discretization"]["h"] / 2 ** (levels - 1)}


def split_state(folder: Path):
    """The simulation of a run folder in its state at t = 1.5: the checkpoint the
    runner kept there (``checkpoint-split.h5``), or the final one of a run that ended
    there. Close it after use."""
    path = folder / SPLIT_CHECKPOINT
    sim = tm.Simulation.from_checkpoint(path if path.exists() else folder / "checkpoint.h5")
    if abs(sim.time - SPLIT_TIME) > 1e-9 * SPLIT_TIME:
        sim.close()
        raise ValueError(f"{folder} holds no state at t = {SPLIT_TIME:g} (run it with run.py)")
    return sim


def split_snapshot(run: dict):
    """(time, points, vorticity) of a run at t = 1.5 on its finest lattice: the field
    export nearest to it for a uniform run, the composite field of the levels for an
    AMR run (from its checkpoint at t = 1.5: the exports hold one grid per level)."""
    if run["levels"] == 1:
        return snapshot_at(field_snapshots(run["folder"]), SPLIT_TIME)
    sim = split_state(run["folder"])
    try:
        x, y, omega = sim.model.lattice_vorticity()
        return (sim.time, np.stack([np.ravel(x), np.ravel(y)], axis=1),
                np.array(omega).ravel())
    finally:
        sim.close()


def error_at_reference_nodes(run: dict, reference, h_ref: float) -> dict:
    """The errors of :func:`error_against` for a run on a mapped (curvilinear) lattice:
    its field at t = 1.5 (``vorticity_at`` of its checkpoint) at every other node of
    the reference snapshot."""
    _, points, values = reference
    keep = np.all(np.rint(points / h_ref).astype(np.int64) % 2 == 0, axis=1)
    sim = split_state(run["folder"])
    try:
        got = sim.vorticity_at(points[keep])
    finally:
        sim.close()
    want = values[keep]
    return {"error_l2": float(np.linalg.norm(got - want) / np.linalg.norm(want)),
            "error_max": float(np.abs(got - want).max() / np.abs(want).max())}


def run_metrics(run: dict) -> dict:
    """The figures of one run that the tables report."""
    d = run["diagnostics"]
    t = d["time"]
    lam = d["aspect_ratio"]
    gamma0 = d["circulation"][0]
    size = math.sqrt(d["angular_impulse"][0] / gamma0)        # radius of gyration
    impulse = np.hypot(d["linear_impulse_x"] - d["linear_impulse_x"][0],
                       d["linear_impulse_y"] - d["linear_impulse_y"][0])
    bump = local_maximum(t, lam, 3.0, 4.5)
    record, summary, scene = run["record"], run["summary"], run["scene"]
    legs = record["legs"]
    end = t[-1]
    samples = [x for leg in legs for x in leg.get("load_samples", [])]
    out = {
        "case": record["case"], "method": record["method"], "profile": record["profile"],
        "h": run["h"], "levels": run["levels"],
        "kernel": scene["discretization"]["remesh_kernel"]
        + (" split" if scene["discretization"].get("remesh_scheme") == "split" else ""),
        "cfl": scene["time"]["lagrangian_cfl"],
        "end": end, "steps": summary["steps"],
        "peak_particles": summary["peak_particles"],
        "mean_particles": summary["particle_steps"] / summary["steps"],
        "wall_time": summary["wall_time"],
        "elapsed": sum(leg["elapsed"] for leg in legs) if all("elapsed" in leg for leg in legs)
        else math.nan,
        # the 1-minute load sampled during the run (runs recorded before the runner
        # sampled it: the mean of the loads before and after the legs)
        "load_mean": float(np.mean(samples)) if samples else
        float(np.mean([x for leg in legs for x in (leg["load_before"][0], leg["load_after"][0])])),
        "load_max": max([*samples, *(x for leg in legs for x in (leg["load_before"][0],
                                                                   leg["load_after"][0]))]),
        "lambda_1.5": float(np.interp(1.5, t, lam)),
        "lambda_max_time": bump[0] if bump else math.nan,
        "lambda_max": bump[1] if bump else math.nan,
        "lambda_7": float(np.interp(7.0, t, lam)) if end >= 7 else math.nan,
        "lambda_min_after_1.5": float(lam[t >= 1.5].min()),
        "max_vorticity_change": float(np.abs(d["max_vorticity"] / d["max_vorticity"][0] - 1).max()),
        "enstrophy_loss": float(1 - d["enstrophy"][-1] / d["enstrophy"][0]),
        "circulation_change": float(np.abs(d["circulation"] / gamma0 - 1).max()),
        "impulse_change": float(impulse.max() / (abs(gamma0) * size)),
        "min_over_max": float((d["min_vorticity"] / d["max_vorticity"]).min()),
        "re_eff_end": effective_reynolds_number(d["circulation"][-1],
                                                d["effective_viscosity"][-1]),
        # the run folders' own location is the machine's: written as <root>
        "command": re.sub(r"\S*/(" + re.escape(record["case"]) + r")\b", r"<root>/\1",
                          " && ".join(leg["command"] for leg in legs)),
    }
    return out


def add_errors(runs: list, metrics: list) -> None:
    """Error at t = 1.5 of every run against the reference case of its method and
    profile, or of the uniform method where its own method has none (NaN for the
    reference itself)."""
    for row in metrics:
        row["error_l2_1.5"] = row["error_max_1.5"] = math.nan
        row["reference"] = ""
    references = {(r["record"]["method"], r["record"]["profile"]): r
                  for r in runs if r["record"]["reference"]}
    snapshots = {}
    for run, row in zip(runs, metrics):
        ref = (references.get((row["method"], row["profile"]))
               or references.get(("uniform", row["profile"])))
        if ref is None or ref is run:
            continue
        if id(ref) not in snapshots:
            snapshots[id(ref)] = split_snapshot(ref)
        if run["mode"] in ("mapped", "agm"):
            errors = error_at_reference_nodes(run, snapshots[id(ref)], ref["h"])
        else:
            errors = error_against(split_snapshot(run), run["h"], snapshots[id(ref)], ref["h"])
        row["error_l2_1.5"], row["error_max_1.5"] = errors["error_l2"], errors["error_max"]
        row["reference"] = ref["record"]["case"]


COLUMNS = [("case", "case", "{}"), ("h", "h (finest)", "{:g}"), ("levels", "levels", "{}"),
           ("kernel", "remesh", "{}"),
           ("cfl", "CFL", "{:g}"), ("end", "t_end", "{:g}"),
           ("peak_particles", "peak particles", "{:,.0f}"), ("steps", "steps", "{}"),
           ("wall_time", "stepping wall (s)", "{:.0f}"), ("elapsed", "command wall (s)", "{:.0f}"),
           ("load_mean", "load mean", "{:.1f}"), ("load_max", "load max", "{:.1f}"),
           ("error_l2_1.5", "rel. L2 err t=1.5", "{:.2e}"),
           ("error_max_1.5", "max err t=1.5", "{:.2e}"),
           ("lambda_1.5", "λ(1.5)", "{:.3f}"), ("lambda_max", "λ local max (3-4.5)", "{:.3f}"),
           ("lambda_max_time", "at t", "{:.2f}"), ("lambda_7", "λ(7)", "{:.3f}"),
           ("max_vorticity_change", "max ω change", "{:.2e}"),
           ("enstrophy_loss", "enstrophy loss", "{:.2e}"),
           ("circulation_change", "Γ change", "{:.1e}"),
           ("impulse_change", "impulse change", "{:.1e}"),
           ("min_over_max", "min ω / max ω", "{:.2e}"), ("re_eff_end", "Re_eff(t_end)", "{:.2e}")]


def _cell(value, fmt) -> str:
    if isinstance(value, float) and math.isnan(value):
        return "—"
    return fmt.format(value)


def markdown_tables(metrics: list) -> str:
    """One table per method, in the order the methods first appear."""
    parts = []
    for method in dict.fromkeys(m["method"] for m in metrics):
        rows = [m for m in metrics if m["method"] == method]
        parts.append(f"### {method}\n")
        parts.append("| " + " | ".join(title for _, title, _ in COLUMNS) + " |")
        parts.append("|" + "---|" * len(COLUMNS))
        for m in rows:
            parts.append("| " + " | ".join(_cell(m[k], f) for k, _, f in COLUMNS) + " |")
        parts.append("")
    return "\n".join(parts)


def write_csv(metrics: list, path: Path) -> None:
    with open(path, "w", newline="") as handle:
        writer = csv.DictWriter(handle, list(metrics[0]))
        writer.writeheader()
        writer.writerows(metrics)


def fluidsim_comparison(runs: list, fluidsim: dict | None) -> str:
    """Lines comparing lambda at t = 0.5 and 1 of the reference runs with fluidsim's."""
    if fluidsim is None:
        return ""
    lines = ["| t | fluidsim 512² (this CSV) | fluidsim (DESIGN.md) | "
             + " | ".join(r["record"]["case"] for r in runs if r["record"]["profile"] == "mmz")
             + " |", "|---|---|---|" + "---|" * sum(r["record"]["profile"] == "mmz" for r in runs)]
    for t, published in FLUIDSIM_PUBLISHED.items():
        ours = float(np.interp(t, fluidsim["time"], fluidsim["aspect_ratio"]))
        cells = [f"{float(np.interp(t, r['diagnostics']['time'], r['diagnostics']['aspect_ratio'])):.4f}"
                 f" ({float(np.interp(t, r['diagnostics']['time'], r['diagnostics']['aspect_ratio'])) - ours:+.4f})"
                 for r in runs if r["record"]["profile"] == "mmz"]
        lines.append(f"| {t:g} | {ours:.4f} | {published:.3f} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _plot_field(ax, snapshot, h, limit, title):
    t, points, values = snapshot
    index = np.rint(points / h).astype(np.int64)
    i0, j0 = index.min(axis=0)
    grid = np.zeros(tuple(index.max(axis=0) - (i0, j0) + 1))
    grid[index[:, 0] - i0, index[:, 1] - j0] = values
    extent = (i0 * h, (i0 + grid.shape[0] - 1) * h, j0 * h, (j0 + grid.shape[1] - 1) * h)
    from matplotlib.colors import TwoSlopeNorm
    image = ax.imshow(grid.T, origin="lower", extent=extent, cmap="RdBu_r",
                      norm=TwoSlopeNorm(0.0, -2.0, 20.0), interpolation="nearest")
    ax.set_xlim(-limit, limit)
    ax.set_ylim(-limit, limit)
    ax.set_aspect("equal")
    ax.set_title(title.format(t=t), fontsize=9)
    ax.tick_params(labelsize=7)
    return image


def figures(runs: list, fluidsim: dict | None, out: Path) -> None:
    """lambda(t), conservation, the initial condition and vorticity snapshots."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    colours = {id(run): plt.cm.tab20(k % 20) for k, run in enumerate(runs)}   # > 10 runs
    fig, ax = plt.subplots(figsize=(7, 4.2))
    for run in runs:
        d = run["diagnostics"]
        ax.plot(d["time"], d["aspect_ratio"], lw=1.2 if run["record"]["reference"] else 0.8,
                label=run["record"]["case"], color=colours[id(run)])
    if fluidsim is not None:
        ax.plot(fluidsim["time"], fluidsim["aspect_ratio"], "k:", lw=1, label="fluidsim 512², 4π box")
    for t, lam, text in LANDMARKS:
        ax.plot([t], [lam], "kx", ms=8, mew=1.5)
        ax.annotate(text, (t, lam), textcoords="offset points", xytext=(4, 6), fontsize=7)
    ax.errorbar([3.75], [1.34], xerr=[[0.25], [0.25]], fmt="none", ecolor="k", lw=0.8)
    ax.axhline(QUARTIC_LEVEL, color="grey", ls="--", lw=0.8)
    ax.annotate("quartic: ~1.42", (0.2, QUARTIC_LEVEL), textcoords="offset points",
                xytext=(0, 3), fontsize=7, color="grey")
    ax.set_xlabel("t")
    ax.set_ylabel("effective aspect ratio λ")
    ax.set_xlim(-0.2, 8.2)
    ax.set_ylim(0.95, 2.05)
    ax.legend(fontsize=7, loc="upper right")
    ax.set_title("Elliptical vortex: λ(t); × published landmarks (Koumoutsakos 1997)", fontsize=9)
    fig.tight_layout()
    fig.savefig(out / "lambda.png", dpi=110)
    plt.close(fig)

    long = [run for run in runs if run["diagnostics"]["time"][-1] > 8.5]
    if long:        # the runs past t = 8 (the t = 24 one), on their own axis
        fig, ax = plt.subplots(figsize=(7, 3.2))
        for run in long:
            d = run["diagnostics"]
            ax.plot(d["time"], d["aspect_ratio"], lw=0.9, label=run["record"]["case"])
        ax.set_xlabel("t")
        ax.set_ylabel("λ")
        ax.legend(fontsize=7)
        ax.set_title("Elliptical vortex: λ(t) of the long runs", fontsize=9)
        fig.tight_layout()
        fig.savefig(out / "lambda-long.png", dpi=110)
        plt.close(fig)

    fig, (a1, a0, a2) = plt.subplots(1, 3, figsize=(13, 3.6))
    for run in runs:
        d = run["diagnostics"]
        label = run["record"]["case"]
        for a in (a1, a0):
            a.plot(d["time"], 100 * (d["max_vorticity"] / d["max_vorticity"][0] - 1), lw=0.9,
                   label=label, color=colours[id(run)])
        a2.plot(d["time"], 100 * (d["enstrophy"] / d["enstrophy"][0] - 1), lw=0.9, label=label,
                color=colours[id(run)])
    for a, title, limit in ((a1, "max ω change (%)", 0.25),
                            (a0, "max ω change (%), within ±0.4%", 0.25),
                            (a2, "enstrophy change (%)", -2.0)):
        a.axhline(limit, color="k", ls="--", lw=0.7)
        if limit > 0:
            a.axhline(-limit, color="k", ls="--", lw=0.7)
        a.set_xlabel("t")
        a.set_title(title, fontsize=9)
    a0.set_ylim(-0.4, 0.4)
    a1.legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(out / "conservation.png", dpi=110)
    plt.close(fig)

    reference = next(r for r in runs if r["record"]["reference"] and r["record"]["profile"] == "mmz")
    snaps = field_snapshots(reference["folder"])
    fig, ax = plt.subplots(figsize=(4, 4))
    image = _plot_field(ax, snaps[0], reference["h"], 2.0, "initial vorticity (MMZ), t = {t:g}")
    fig.colorbar(image, ax=ax, shrink=0.8)
    fig.tight_layout()
    fig.savefig(out / "initial.png", dpi=100)
    plt.close(fig)

    times = [1.5, 3.0, 4.0, 6.0, 8.0]
    quartic = next((r for r in runs if r["record"]["reference"]
                    and r["record"]["profile"] == "quartic"), None)
    rows = [reference] + ([quartic] if quartic else [])
    fig, axes = plt.subplots(len(rows), len(times), figsize=(2.3 * len(times), 2.4 * len(rows)),
                             squeeze=False)
    for row, run in zip(axes, rows):
        snaps = field_snapshots(run["folder"])
        for ax, t in zip(row, times):
            image = _plot_field(ax, snapshot_at(snaps, t), run["h"], 2.5, "t = {t:.2f}")
        row[0].set_ylabel(f"{run['record']['profile']}, h = {run['h']:g}", fontsize=8)
    fig.colorbar(image, ax=axes, shrink=0.7)
    fig.savefig(out / "vorticity.png", dpi=80)
    plt.close(fig)


def _draw_levels(ax, outlines) -> None:
    """The boundary of every refined level (``AmrModel.level_outlines``: the
    blocks of level l - 1 that level l owns, drawn as the 0.5 contour of that flag at
    the block centres, as ``taichi_mr.io.figures`` does)."""
    for l, (bx, by, area) in enumerate(outlines, start=1):
        if area.any() and min(area.shape) > 1:
            ax.contour(bx, by, area.astype(float), levels=[0.5], colors=f"C{l}",
                       linewidths=1.0)
            ax.plot([], [], color=f"C{l}", lw=1.0, label=f"level {l} boundary")


def closeup(run: dict, path: Path) -> None:
    """An AMR or AGM run's vorticity at t = 1.5, the whole vortex (the close-up's window
    marked) and the filament region (CLOSEUP), with the level boundaries (AMR) or every
    fourth line of the mapped particle lattice (AGM) drawn over it."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import TwoSlopeNorm
    from matplotlib.patches import Rectangle

    sim = split_state(run["folder"])
    try:
        x, y, omega = (np.array(a) for a in sim.model.lattice_vorticity())
        mapped = hasattr(sim, "lattice_lines")
        outlines = sim.model.lattice_lines() if mapped else sim.model.level_outlines()
        described = (f"mapped lattice, reference h = {sim.model.h:g}, stretch "
                     f"{sim.diagnostics().get('map_stretch', 1.0):.2f}" if mapped else
                     "level spacings h = " + ", ".join(f"{level.h:g}"
                                                       for level in sim.model.hierarchy.levels))
        t = sim.time
    finally:
        sim.close()
    x0, x1, y0, y1 = CLOSEUP
    fig, axes = plt.subplots(1, 2, figsize=(10.5, 4.6))
    windows = ((-OVERVIEW, OVERVIEW, -OVERVIEW, OVERVIEW), CLOSEUP)
    # the close-up's colours stretched to the filament's few units of vorticity
    norms = (TwoSlopeNorm(0.0, -2.0, 20.0), TwoSlopeNorm(0.0, -0.5, 5.0))
    for ax, window, norm in zip(axes, windows, norms):
        image = ax.pcolormesh(x, y, omega, shading="gouraud" if mapped else "nearest",
                              cmap="RdBu_r", norm=norm, rasterized=True)
        if mapped:
            for line_x, line_y in outlines:
                ax.plot(line_x, line_y, color="0.35", lw=0.3)
        else:
            _draw_levels(ax, outlines)
        ax.set_xlim(window[0], window[1])
        ax.set_ylim(window[2], window[3])
        ax.set_aspect("equal")
        ax.tick_params(labelsize=7)
        fig.colorbar(image, ax=ax, shrink=0.8, extend="both")
    axes[0].add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, fill=False, ec="k", lw=0.8, ls="--"))
    if not mapped:
        axes[0].legend(fontsize=7, loc="upper left")
    axes[0].set_title(f"{run['record']['case']}: ω, t = {t:.2f}\n{described}", fontsize=9)
    axes[1].set_title("dashed box: the outer filament"
                      + ("" if mapped else " and the finest level's edge")
                      + "\n(colour scale -0.5 ... 5)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--root", type=Path, default=Path("runs/elliptical-vortex"))
    parser.add_argument("--out", type=Path, default=Path("docs/benchmarks/elliptical-vortex"))
    args = parser.parse_args(argv)
    folders = sorted(p.parent for p in args.root.glob("*/benchmark.json"))
    if not folders:
        raise SystemExit(f"no run folders with benchmark.json under {args.root}; run run.py first")
    runs = [load_run(f) for f in folders]
    runs.sort(key=lambda r: (r["record"]["method"] != "uniform", r["record"]["method"],
                             r["record"]["profile"], r["h"], r["record"]["case"]))
    metrics = [run_metrics(r) for r in runs]
    add_errors(runs, metrics)
    args.out.mkdir(parents=True, exist_ok=True)
    fluidsim_path = args.out / FLUIDSIM_CSV
    fluidsim = read_diagnostics(fluidsim_path) if fluidsim_path.exists() else None
    write_csv(metrics, args.out / "results.csv")
    text = markdown_tables(metrics) + "\n" + fluidsim_comparison(runs, fluidsim)
    (args.out / "results.md").write_text(text)
    figures(runs, fluidsim, args.out)
    for mode in ("amr", "agm"):       # the finest run of each
        mine = [r for r in runs if r["mode"] == mode and r["record"]["profile"] == "mmz"]
        if mine:
            closeup(min(mine, key=lambda r: (r["h"], -r["levels"])),
                    args.out / f"{mode}-closeup.png")
    print(text)


if __name__ == "__main__":
    main()
