"""Convergence and work-precision studies: error against spacing and against run time.

A :class:`Study` is a base scene, a set of methods (each a name and scene overrides), a
list of spacings, an error functional and a reference: the exact solution where the
scene has one, otherwise the finest run of each method (self-convergence). For every
run it records the errors, the wall time of the stepping (Taichi compilation and FFT
kernel precomputation excluded: every run follows a warm-up of the same scene, see
:func:`warm_up`), the peak and mean particle count, the steps and the particle-steps per second.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..scenes.schema import Scene
from ..simulation import Callback, Simulation
from .errors import exact_vorticity_errors, fitted_order


@dataclass
class Method:
    """One curve of a study: a name, scene overrides and the order it should show.

    ``spacings`` / ``quick_spacings`` replace the study's ladder for this method (an AMR
    method sweeps its level-0 spacing, whose finest level is finer)."""

    name: str
    overrides: dict
    expected_order: float
    spacings: list | None = None
    quick_spacings: list | None = None

    def ladder(self, study: "Study", quick: bool) -> list:
        """The spacings this method runs at."""
        if quick:
            return self.quick_spacings or study.quick_spacings
        return self.spacings or study.spacings


@dataclass
class Study:
    """A named sweep of runs and the way their errors are measured."""

    name: str
    description: str
    scene: dict
    methods: list
    spacings: list
    quick_spacings: list
    reference: str = "exact"          # or "finest"
    end_time: float | None = None
    quick_end_time: float | None = None
    history: str | None = field(default=None)   # diagnostic compared along the run
    history_start: float = 0.0      # compared from this time on (an impulsive start's
    history_relative: bool = False  # singular first instants left out), relative to
                                    # the reference's largest |value| there if asked
    error: str = "error_l2"         # the result column the fitted order and figures use


def method_scene(study: Study, method: Method, h: float, end: float | None) -> Scene:
    """The scene of one run of a study: its scene with the method's overrides, the
    spacing h and (if given) the end time."""
    overrides = {"discretization.h": h, **method.overrides}
    if end is not None:
        overrides["time.end"] = end
    return Scene.from_dict(study.scene, study.name, overrides=overrides)


def _self_errors(sim: Simulation, reference: Simulation) -> dict:
    """Errors of the run's lattice field against the reference's at the same points;
    the L2 norm weighs each node by the lattice's cell (the finest level's for AMR)."""
    x, y, omega = sim.model.lattice_vorticity()
    points = np.stack([x.ravel(), y.ravel()], axis=1)
    exact = reference.vorticity_at(points).reshape(omega.shape)
    diff = omega - exact
    spacing = float(x[1, 0] - x[0, 0]) if omega.shape[0] > 1 else sim.model.h
    return {"l2": float(np.sqrt((diff**2).sum()) * spacing),
            "max": float(np.abs(diff).max()),
            "relative_max": float(np.abs(diff).max() / np.abs(exact).max())}


def history_error(series, reference_series, start: float = 0.0,
                  relative: bool = False) -> float:
    """max |value - reference| over the times of ``series`` (pairs (t, value)) from
    ``start`` to the end of both, the reference interpolated there; ``relative``: over
    the reference's largest |value| on those times. NaN where no time is compared."""
    times, values = np.array(series, dtype=float).T
    ref_t, ref_v = np.array(reference_series, dtype=float).T
    compared = (times >= start) & (times <= min(times[-1], ref_t[-1]))
    if not compared.any():
        return float("nan")
    ref = np.interp(times[compared], ref_t, ref_v)
    error = float(np.abs(values[compared] - ref).max())
    return error / float(np.abs(ref).max()) if relative else error


def _run(scene: Scene, history: str | None):
    """Run a scene; with ``history``, sample that diagnostic every 5 steps (outside the
    timed stepping)."""
    sim = Simulation(scene)
    series = []

    def record(s):
        series.append((s.time, s.diagnostics(energy=history == "energy")[history]))

    if history:
        record(sim)
    sim.run(callbacks=[Callback(record, every=5)] if history else [])
    if history:
        record(sim)
    return sim, series


#: The most steps a warm-up takes waiting for every level to hold particles (behind a
#: cylinder the coarse levels may stay empty for the whole run).
WARM_UP_STEPS = 500


def warm_up(scene: Scene) -> None:
    """Compile the kernels and fill the FFT caches that a run of ``scene`` uses: two
    steps, and on nested levels on until every level holds particles (a level's
    kernels compile when it first does: in the elliptical vortex on two levels from
    h = 0.02 at step 80), the scene's end or :data:`WARM_UP_STEPS`."""
    with Simulation(scene) as warm:
        warm.step()
        warm.step()
        counts = getattr(warm.model, "level_particles", None)
        while counts is not None and min(counts()) == 0 and warm.time < warm.end_time \
                and warm.step_count < WARM_UP_STEPS:
            warm.step()


def run_study(study: Study, quick: bool = False, progress=print) -> list:
    """Run every method at every spacing; returns one result row (dict) per run."""
    end = study.quick_end_time if quick else study.end_time
    rows = []
    for method in study.methods:
        spacings = method.ladder(study, quick)
        reference = reference_series = None
        if study.reference == "finest":
            finest = min(spacings)
            reference, reference_series = _run(method_scene(study, method, finest, end), study.history)
            spacings_run = [h for h in spacings if h != finest]
        else:
            spacings_run = list(spacings)
        try:
            for h in sorted(spacings_run, reverse=True):
                scene = method_scene(study, method, h, end)
                warm_up(scene)
                sim, series = _run(scene, study.history)
                with sim:
                    errors = (exact_vorticity_errors(sim) if reference is None
                              else _self_errors(sim, reference))
                    row = {
                        "study": study.name, "method": method.name, "h": h,
                        "reference": "exact" if reference is None else f"finest (h = {min(spacings):g})",
                        "error_l2": errors["l2"], "error_max": errors["max"],
                        "wall_time": sim.wall_time, "steps": sim.step_count,
                        "peak_particles": sim.peak_particles,
                        "mean_particles": sim.particle_steps / max(sim.step_count, 1),
                        "particle_steps_per_second": sim.particle_steps / max(sim.wall_time, 1e-12),
                    }
                    if study.history:
                        row[f"error_{study.history}"] = history_error(
                            series, reference_series, study.history_start,
                            study.history_relative)
                rows.append(row)
                if progress:
                    progress(f"{study.name} {method.name} h={h:g}: {study.error} "
                             f"{row[study.error]:.3e}, {row['wall_time']:.2f} s")
        finally:
            if reference is not None:
                reference.close()
    return rows


def fitted_orders(study: Study, rows: list) -> dict:
    """Fitted order of the study's error per method (None with fewer than three
    resolutions)."""
    orders = {}
    for method in study.methods:
        mine = [r for r in rows if r["method"] == method.name]
        if len(mine) >= 3:
            orders[method.name] = fitted_order([r["h"] for r in mine],
                                               [r[study.error] for r in mine])
        else:
            orders[method.name] = None
    return orders


def write_results(study: Study, rows: list, out: Path) -> dict:
    """Write results.csv, results.md and the two PNG figures; returns the fitted orders."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    orders = fitted_orders(study, rows)
    columns = list(rows[0])
    with open(out / "results.csv", "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=columns)
        writer.writeheader()
        writer.writerows(rows)
    lines = [f"# Study `{study.name}`", "", study.description, "",
             "Wall time excludes Taichi compilation (every run is preceded by a warm-up of two "
             "steps, on nested levels until every level holds particles or "
             f"{WARM_UP_STEPS} steps).", "",
             "| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    for r in rows:
        lines.append("| " + " | ".join(
            f"{v:.4g}" if isinstance(v, float) else str(v) for v in r.values()) + " |")
    lines += ["", f"| method | fitted order of {study.error} | expected |", "|---|---|---|"]
    for m in study.methods:
        o = orders[m.name]
        lines.append(f"| {m.name} | {'n/a' if o is None else f'{o:.2f}'} | {m.expected_order:g} |")
    (out / "results.md").write_text("\n".join(lines) + "\n")
    _figures(study, rows, orders, out)
    return orders


#: The figures' axis label of a study's error column.
ERROR_LABELS = {"error_l2": "L2 vorticity error",
                "error_drag_coefficient": "drag history error (of the largest drag)"}


def _figures(study: Study, rows: list, orders: dict, out: Path) -> None:
    try:
        import matplotlib
    except ImportError:
        return
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib import ticker
    fig, (left, right) = plt.subplots(1, 2, figsize=(10, 4), dpi=100)
    for method in study.methods:
        mine = [r for r in rows if r["method"] == method.name]
        if not mine:
            continue
        h = np.array([r["h"] for r in mine])
        e = np.array([r[study.error] for r in mine])
        t = np.array([r["wall_time"] for r in mine])
        o = orders[method.name]
        label = method.name + ("" if o is None else f" (rate {o:.2f})")
        left.loglog(h, e, "o-", label=label)
        slope = h.max() ** -method.expected_order * e[np.argmax(h)]
        left.loglog(h, slope * h ** method.expected_order, ":", color="grey")
        right.loglog(t, e, "o-", label=method.name)
    left.set_xlabel("spacing h")
    axis_label = ERROR_LABELS.get(study.error, study.error)
    left.set_ylabel(axis_label)
    left.set_title(f"{study.name}: error against spacing (dotted: expected slope)")
    left.legend(fontsize=7)
    right.set_xlabel("wall time [s] (compilation excluded)")
    right.set_ylabel(axis_label)
    right.set_title("work-precision")
    right.legend(fontsize=7)
    for axis, limits in ((left.xaxis, left.get_xlim()), (left.yaxis, left.get_ylim()),
                         (right.xaxis, right.get_xlim()), (right.yaxis, right.get_ylim())):
        # plain numbers, at 1, 2 and 5 per decade over two decades or less, where the
        # default labels every minor tick in scientific notation, over each other
        decades = np.log10(max(limits) / min(limits))
        subs = (1.0, 2.0, 5.0) if decades <= 2 else (1.0,)
        axis.set_major_locator(ticker.LogLocator(base=10, subs=subs))
        axis.set_major_formatter(ticker.FuncFormatter(lambda value, _: f"{value:g}"))
        axis.set_minor_formatter(ticker.NullFormatter())
    fig.tight_layout()
    fig.savefig(out / f"{study.name}.png")
    plt.close(fig)

