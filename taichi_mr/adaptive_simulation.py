"""The remeshed vortex method on an adaptive global map (``multiresolution.mode = "agm"``).

An :class:`~taichi_mr.multiresolution.adaptive_level.AdaptiveLevelSolver` holds the
particles on a uniform lattice of spacing ``discretization.h`` in the box of half-widths
``multiresolution.map.half_widths`` about ``domain.origin``; a cubic B-spline map of
``multiresolution.agm.cells`` cells per axis moves its nodes so that the particles
crowd where the monitor of the vorticity is large (``[multiresolution.agm]``,
docs/agm.md). Everything else is the mapped mode's (:mod:`taichi_mr.mapped_simulation`):
blob velocity by direct sum or FMM, Heun's RK2, remeshing in x_hat, anisotropic PSE.

The time step is C / max(max |omega|, 1 / tau): the map's relaxation rate 1 / tau is
a rate of strain of the reference lattice, bounded like the flow's. Diagnostics add
``map_reinitialisations`` (guard events so far) and ``map_stretch`` (largest over
smallest local scale of the map); checkpoints hold the map's node values.
"""

from __future__ import annotations

import numpy as np

from .mapped_simulation import MappedSimulation
from .multiresolution.adaptive_level import AdaptiveLevelSolver
from .multiresolution.adaptive_map import MapAdaptation, MapGuard
from .simulation import register_mode


@register_mode("agm")
class AdaptiveSimulation(MappedSimulation):
    """A simulation of one level on an adaptive global map (see the module docstring)."""

    def _build_solver_of_level(self, vorticity, **options) -> AdaptiveLevelSolver:
        get = self.scene.get
        origin = np.asarray(get("domain.origin"), dtype=float)
        half = np.asarray(get("multiresolution.map.half_widths"), dtype=float)
        adaptation = MapAdaptation(
            monitor=get("multiresolution.agm.monitor"), alpha=get("multiresolution.agm.alpha"),
            relaxation_time=get("multiresolution.agm.relaxation_time"),
            flow_fraction=get("multiresolution.agm.flow_fraction"),
            smoothing=get("multiresolution.agm.smoothing"),
            max_ratio=get("multiresolution.agm.max_ratio"))
        guard = MapGuard(get("multiresolution.agm.max_stretch"),
                         get("multiresolution.agm.max_grading"),
                         get("multiresolution.agm.max_aspect"))
        cells = get("multiresolution.agm.cells")
        return AdaptiveLevelSolver(np.stack([origin - half, origin + half], axis=1), self.h,
                                   self.viscosity, vorticity, [cells, cells], adaptation,
                                   guard, **options)

    def _assemble(self) -> None:
        super()._assemble()
        self.solver.check_start(self.stable_dt())

    def _gradient_bound(self) -> float:
        """max(max |omega|, 1 / tau): the flow's and the map's rates of strain."""
        return max(super()._gradient_bound(), 1.0 / self.solver.adaptation.relaxation_time)

    def map_stretch(self) -> float:
        """Largest over smallest local scale (det DF)^(1/2) on the particle lattice."""
        scale = np.sqrt(self.solver.map.determinant(self.solver.reference))
        return float(scale.max() / scale.min())

    def diagnostics(self) -> dict:
        """The mapped mode's diagnostics plus the map's re-initialisations and stretch."""
        out = super().diagnostics()
        out["map_reinitialisations"] = self.solver.reinitialisations
        out["map_stretch"] = self.map_stretch()
        return out

    # -- checkpoints: the map's node values as well --------------------------------------
    def _save_fields(self, group) -> None:
        super()._save_fields(group)
        group.attrs["map_reinitialisations"] = self.solver.reinitialisations
        group.create_dataset("map_coefficients", data=self.solver.map.coefficients)

    def _load_fields(self, group) -> None:
        solver = self.solver
        solver.set_map(solver.map.with_coefficients(
            np.array(group["map_coefficients"][()], dtype=np.float64)))
        solver.reinitialisations = int(group.attrs["map_reinitialisations"])
        super()._load_fields(group)
