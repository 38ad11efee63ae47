"""Error functionals of a simulation against the exact solution of its scene."""

from __future__ import annotations

import numpy as np

from ..errors import SceneError
from ..scenes.initial import total_vorticity


def exact_vorticity_errors(sim) -> dict:
    """L2 and max-norm errors of the lattice vorticity against the exact solution.

    The exact field is the superposition of the scene's vortices at the current time;
    every vortex must have an exact solution (Lamb-Oseen, Gaussian, Perlman (inviscid),
    Taylor-Green). The L2 norm is sqrt(sum (omega - exact)^2 h^2) over the support's
    box, h the spacing of the nodes the field is given on (the finest level's for nested
    levels, the reference lattice's for a mapped one).
    """
    for n, vortex in enumerate(sim.model.vortices):
        steady = vortex.kind != "perlman" or sim.model.viscosity == 0
        if not (vortex.has_exact_solution and steady):
            raise SceneError(f"initial.vortex[{n}] ({vortex.kind}) has no exact solution here.")
    unbounded = sim.scene.get("domain.kind") != "periodic"
    if len(sim.model.vortices) > 1 and sim.model.viscosity == 0 and unbounded:
        raise SceneError("a superposition of vortices has no exact inviscid solution.")
    x, y, omega = sim.model.lattice_vorticity()
    exact = total_vorticity(sim.model.vortices, x, y, sim.time, sim.model.viscosity)
    diff = omega - exact
    # nested levels give their composite field on the finest level's nodes
    h = sim.model.levels[-1].h if hasattr(sim.model, "levels") else sim.model.h
    return {"l2": float(np.sqrt((diff**2).sum()) * h),
            "max": float(np.abs(diff).max()),
            "relative_max": float(np.abs(diff).max() / np.abs(exact).max())}


def fitted_order(spacings, errors) -> float:
    """Least-squares slope of log(error) against log(spacing) over all points."""
    spacings = np.asarray(spacings, dtype=float)
    errors = np.asarray(errors, dtype=float)
    if len(spacings) < 3:
        raise ValueError("an order is fitted from at least three resolutions")
    return float(np.polyfit(np.log(spacings), np.log(errors), 1)[0])
