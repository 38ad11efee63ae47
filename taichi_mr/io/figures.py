"""PNG figures of a simulation (matplotlib, the ``plot`` extra)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..bodies.geometry import build_bodies
from ..errors import SceneError
from ..parallel.world import world
from .diagnostics_file import read_diagnostics
from .files import replacing, write_failure


def _pyplot():
    try:
        import matplotlib
    except ImportError:
        raise SceneError("figures need matplotlib: pip install 'taichi_mr[plot]'.") from None
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def save_vorticity_png(sim, path, title: str | None = None, window=None) -> Path:
    """Write a PNG of the lattice vorticity (diverging colours about zero).

    AMR runs get their level boundaries drawn, mapped runs every few lines of their
    particle lattice, body-fitted levels their vorticity over the Cartesian one;
    ``window`` ((x0, x1), (y0, y1)) shows a close-up."""
    x, y, omega = sim.model.lattice_vorticity()        # on every rank
    if not world().root:
        return Path(path)
    plt = _pyplot()
    fitted = getattr(sim.model, "fitted_vorticity", None)
    overlays = fitted() if fitted else []
    peak = max([float(np.abs(omega).max())] + [float(np.abs(w).max()) for *_, w in overlays]) \
        or 1.0
    fig, ax = plt.subplots(figsize=(5, 5), dpi=110)
    lines = getattr(sim.model, "lattice_lines", None)
    # the nodes' own coordinates; a mapped (curvilinear) lattice is shaded between them
    image = ax.pcolormesh(x, y, omega, shading="gouraud" if lines else "nearest",
                          cmap="RdBu_r", vmin=-peak, vmax=peak, rasterized=True)
    for ox, oy, ow in overlays:         # body-fitted levels, drawn over the Cartesian one
        ax.pcolormesh(ox, oy, ow, shading="gouraud", cmap="RdBu_r", vmin=-peak, vmax=peak,
                      rasterized=True)
    fig.colorbar(image, ax=ax, shrink=0.8, label="vorticity")
    outlines = getattr(sim.model, "level_outlines", None)
    for l, (bx, by, area) in enumerate(outlines() if outlines else (), start=1):
        if area.any() and min(area.shape) > 1:
            ax.contour(bx, by, area.astype(float), levels=[0.5], colors=f"C{l % 10}",
                       linewidths=0.8)
            ax.plot([], [], color=f"C{l % 10}", linewidth=0.8, label=f"level {l}")
    if outlines and ax.get_legend_handles_labels()[0]:
        ax.legend(loc="upper right", fontsize="small")
    for line_x, line_y in (lines() if lines else ()):
        ax.plot(line_x, line_y, color="0.35", linewidth=0.3)
    for body in build_bodies(sim.scene.bodies):
        ax.add_patch(plt.Polygon(body.at(sim.time).outline(256)[0], closed=True,
                                 fill=False, color="k", linewidth=0.8))
    if window is not None:
        ax.set_xlim(*window[0])
        ax.set_ylim(*window[1])
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    ax.set_aspect("equal")
    ax.set_title(title or f"{sim.scene.name}, t = {sim.time:.3g}")
    return _save(plt, fig, path)


def save_velocity_profile_png(sim, path, title: str | None = None) -> Path:
    """Write a PNG of a 1D run: u at the particles over x, and the physical particle
    spacing (log scale) that an adaptive map varies."""
    plt = _pyplot()
    x, fields = sim.model.line_fields()
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(6, 5.5), dpi=110, sharex=True)
    top.plot(x, fields["u"], ".-", ms=3, lw=0.8)
    top.set_ylabel("u")
    top.set_title(title or f"{sim.scene.name}, t = {sim.time:.4g}, {len(x) - 2} particles, "
                  f"max |u_x| = {np.abs(fields['u_x']).max():.6g}", fontsize=9)
    bottom.semilogy(0.5 * (x[1:] + x[:-1]), np.diff(x), ".-", ms=3, lw=0.8)
    bottom.set_ylabel("particle spacing")
    bottom.set_xlabel("x")
    return _save(plt, fig, path)


def save_final_figures(sim, folder) -> None:
    """The figures a run folder ends with: ``vorticity.png`` in 2D, ``velocity.png`` in
    1D, and ``forces.png`` where the scene has bodies (a failed write raises
    :class:`~taichi_mr.io.files.OutputError`)."""
    folder = Path(folder)
    saves = [(save_velocity_profile_png, "velocity.png") if sim.dimension == 1
             else (save_vorticity_png, "vorticity.png")]
    if sim.scene.bodies and world().root:         # from rank 0's diagnostics.csv
        saves.append((lambda sim, path: save_forces_png(
            folder / "diagnostics.csv", path, f"{sim.scene.name}, t = 0 to {sim.time:.4g}"),
            "forces.png"))
    for save, name in saves:
        path = folder / name
        try:
            save(sim, path)
        except OSError as err:
            raise write_failure(path, err) from None


def save_forces_png(diagnostics, path, title: str = "") -> Path:
    """Write a PNG of the force coefficients of a run's ``diagnostics.csv`` against
    time: every drag and lift column, the penalization estimate solid, the impulse
    estimate dashed; the drag axis ends at twice the largest drag of the run's second
    half (an impulsive start's drag is unbounded as t -> 0)."""
    plt = _pyplot()
    columns = read_diagnostics(diagnostics)
    time = columns["time"]
    fig, (drag, lift) = plt.subplots(2, 1, figsize=(6, 5.5), dpi=110, sharex=True)
    top = 0.0
    for column, values in columns.items():
        if column.startswith(("drag_coefficient", "lift_coefficient")):
            ax = drag if column.startswith("drag") else lift
            ax.plot(time, values, "--" if "impulse" in column else "-", lw=0.9,
                    label=column)
            if ax is drag and np.isfinite(values[len(values) // 2:]).any():
                top = max(top, 2 * np.nanmax(np.abs(values[len(values) // 2:])))
    if top > 0:
        drag.set_ylim(0, top)
    for ax, name in ((drag, "drag coefficient"), (lift, "lift coefficient")):
        ax.set_ylabel(name)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize="small")
    drag.set_title(title, fontsize=9)
    lift.set_xlabel("t")
    return _save(plt, fig, path)


def _save(plt, fig, path) -> Path:
    """Write ``fig`` to ``path`` atomically and close it."""
    fig.tight_layout()
    path = Path(path)
    try:
        with replacing(path) as partial:
            fig.savefig(partial, format="png")
    finally:
        plt.close(fig)
    return path
