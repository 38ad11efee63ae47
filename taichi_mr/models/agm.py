"""The remeshed vortex method on an adaptive global map (``multiresolution.mode = "agm"``).

An :class:`~taichi_mr.multiresolution.adaptive_level.AdaptiveLevelSolver` holds the
particles on a uniform lattice of spacing ``discretization.h`` in the box of half-widths
``multiresolution.map.half_widths`` about ``domain.origin``; a cubic B-spline map of
``multiresolution.agm.cells`` cells per axis moves its nodes so that the particles
crowd where the monitor of the vorticity is large (``[multiresolution.agm]``,
docs/agm.md). Everything else is the mapped mode's (:mod:`taichi_mr.models.mapped`):
blob velocity by direct sum or FMM, Heun's RK2, remeshing in x_hat, anisotropic PSE.

The rate that bounds the time step is max(max |omega|, 1 / tau): the map's relaxation
rate 1 / tau is a rate of strain of the reference lattice, bounded like the flow's.
Diagnostics add ``map_reinitialisations`` (guard events so far) and ``map_stretch``
(largest over smallest local scale of the map); the state holds the map's node values.
"""

from __future__ import annotations

import numpy as np

from ..multiresolution.adaptive_level import AdaptiveLevelSolver
from ..multiresolution.adaptive_map import MapAdaptation, MapGuard
from ..stepping.timestep import scene_dt
from .mapped import MappedModel


def map_adaptation(scene) -> MapAdaptation:
    """The relaxation of an adaptive map that ``[multiresolution.agm]`` describes."""
    get = scene.get
    return MapAdaptation(
        monitor=get("multiresolution.agm.monitor"), alpha=get("multiresolution.agm.alpha"),
        relaxation_time=get("multiresolution.agm.relaxation_time"),
        flow_fraction=get("multiresolution.agm.flow_fraction"),
        smoothing=get("multiresolution.agm.smoothing"),
        max_ratio=get("multiresolution.agm.max_ratio"))


class AdaptiveModel(MappedModel):
    """The particles of one level on an adaptive global map (see the module docstring)."""

    def __init__(self, scene, clock):
        super().__init__(scene, clock)
        try:
            self.solver.check_start(scene_dt(scene, self.rate()))
        except BaseException:
            self.close()
            raise

    def _build_solver(self, scene, vorticity, **options) -> AdaptiveLevelSolver:
        """The level's particle solver on a fresh adaptive map of the scene's box."""
        get = scene.get
        origin = np.asarray(get("domain.origin"), dtype=float)
        half = np.asarray(get("multiresolution.map.half_widths"), dtype=float)
        guard = MapGuard(get("multiresolution.agm.max_stretch"),
                         get("multiresolution.agm.max_grading"),
                         get("multiresolution.agm.max_aspect"))
        cells = get("multiresolution.agm.cells")
        return AdaptiveLevelSolver(np.stack([origin - half, origin + half], axis=1), self.h,
                                   self.viscosity, vorticity, [cells, cells],
                                   map_adaptation(scene), guard, **options)

    def rate(self) -> float:
        """max(max |omega|, 1 / tau): the flow's and the map's rates of strain."""
        return max(super().rate(), 1.0 / self.solver.adaptation.relaxation_time)

    def map_stretch(self) -> float:
        """Largest over smallest local scale (det DF)^(1/2) on the particle lattice."""
        scale = np.sqrt(self.solver.map.determinant(self.solver.reference))
        return float(scale.max() / scale.min())

    def diagnostics(self, energy: bool = True) -> dict:
        """The mapped mode's diagnostics plus the map's re-initialisations and stretch."""
        return super().diagnostics(energy) | {"map_reinitialisations": self.solver.reinitialisations,
                                        "map_stretch": self.map_stretch()}

    def state(self) -> dict:
        """The mapped mode's state and the map's node values."""
        return super().state() | {"map_reinitialisations": self.solver.reinitialisations,
                                  "map_coefficients": self.solver.map.coefficients}

    def restore(self, state: dict) -> None:
        """The map's node values first, then the mapped mode's state."""
        solver = self.solver
        solver.set_map(solver.map.with_coefficients(
            np.array(state["map_coefficients"], dtype=np.float64)))
        solver.reinitialisations = int(state["map_reinitialisations"])
        super().restore(state)
