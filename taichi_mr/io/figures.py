"""PNG figures of a simulation (matplotlib, the ``plot`` extra)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import SceneError
from .files import replacing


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
    particle lattice; ``window`` ((x0, x1), (y0, y1)) shows a close-up."""
    plt = _pyplot()
    x, y, omega = sim.lattice_vorticity()
    peak = float(np.abs(omega).max()) or 1.0
    fig, ax = plt.subplots(figsize=(5, 5), dpi=110)
    lines = getattr(sim, "lattice_lines", None)
    # the nodes' own coordinates; a mapped (curvilinear) lattice is shaded between them
    image = ax.pcolormesh(x, y, omega, shading="gouraud" if lines else "nearest",
                          cmap="RdBu_r", vmin=-peak, vmax=peak, rasterized=True)
    fig.colorbar(image, ax=ax, shrink=0.8, label="vorticity")
    outlines = getattr(sim, "level_outlines", None)
    for l, (bx, by, area) in enumerate(outlines() if outlines else (), start=1):
        if area.any() and min(area.shape) > 1:
            ax.contour(bx, by, area.astype(float), levels=[0.5], colors=f"C{l % 10}",
                       linewidths=0.8)
            ax.plot([], [], color=f"C{l % 10}", linewidth=0.8, label=f"level {l}")
    if outlines and ax.get_legend_handles_labels()[0]:
        ax.legend(loc="upper right", fontsize="small")
    for line_x, line_y in (lines() if lines else ()):
        ax.plot(line_x, line_y, color="0.35", linewidth=0.3)
    if window is not None:
        ax.set_xlim(*window[0])
        ax.set_ylim(*window[1])
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    ax.set_aspect("equal")
    ax.set_title(title or f"{sim.scene.name}, t = {sim.time:.3g}")
    fig.tight_layout()
    path = Path(path)
    try:
        with replacing(path) as partial:
            fig.savefig(partial, format="png")
    finally:
        plt.close(fig)
    return path
