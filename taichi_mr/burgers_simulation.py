"""Viscous Burgers in 1D (``flow.equation = "burgers"``): the AGM's classic test as a scene.

u_t + u u_x = nu u_xx on ``domain.interval`` with walls (u = 0) at both ends, from
the ``[initial.velocity]`` profile, by the remeshed Lagrangian particles of
:class:`~taichi_mr.multiresolution.burgers.BurgersAGM` (docs/agm.md, "1D"):

- ``multiresolution.mode = "agm"``: particles uniform in the reference coordinate of a
  cubic B-spline map of ``multiresolution.agm.cells`` cells whose nodes follow the
  flow and relax towards equidistribution of the ``[multiresolution.agm]`` monitor; the
  guard's ``max_stretch`` and ``max_grading`` bound the map (``max_aspect`` is a 2D
  bound); a map that would cross them is re-initialised;
- ``multiresolution.mode = "uniform"``: the same particles on the identity map.

The particles live in NumPy arrays; the map is evaluated by the Taichi kernel of
:mod:`taichi_mr.kernels.bspline` on the CPU in f64 (the scene must keep
``backend.arch = "cpu"`` and ``backend.precision = "f64"``).

``discretization.h`` is the reference spacing: (hi - lo) / h cells, one particle on
each interior node. ``discretization.remesh_kernel`` remeshes, the diffusion is the
fourth-order mapped PSE (the ``pse_*`` keys are 2D ones), the step is
``time.lagrangian_cfl`` / max(|u_x|, |d_hat w|) (at most tau / 2 on an adaptive map),
or ``time.dt``.

Diagnostics: ``circulation`` (the integral of u), ``wall_flux`` (what the walls took
out of it), ``circulation_balance`` (circulation - wall_flux - its initial value: zero
to round-off through remeshing, adaptation and re-initialisation), ``energy``
(1/2 the integral of u^2), ``max_slope`` (max |u_x|), ``max_velocity``,
``min_velocity``, ``min_spacing`` (the smallest physical particle spacing),
``map_reinitialisations`` and ``map_stretch``. Exports: ``fields_<step>.vtu`` polylines
listed in ``fields.pvd`` and ``velocity.png`` (see docs/outputs.md).
"""

from __future__ import annotations

import math
import time as wallclock

import numpy as np

from . import backend
from .errors import NumericalError, SceneError
from .multiresolution.adaptive_map import MapAdaptation, MapGuard
from .multiresolution.burgers import BurgersAGM, central_difference
from .scenes.initial import velocity_profile
from .simulation import Simulation, SolverClock, as_scene, register_mode

WALL_TOLERANCE = 1e-9


@register_mode("agm", equation="burgers")
@register_mode("uniform", equation="burgers")
class BurgersSimulation(SolverClock, Simulation):
    """A 1D viscous Burgers run of one scene (see the module docstring)."""

    dimension = 1

    def __init__(self, scene):
        self.scene = as_scene(scene)
        get = self.scene.get
        backend.init(get("backend.arch"), get("backend.precision"))
        lo, hi = get("domain.interval")
        self.h = get("discretization.h")
        cells = (hi - lo) / self.h
        if abs(cells - round(cells)) > 1e-9 * cells or round(cells) < 9:
            raise SceneError(
                f"discretization.h = {self.h:g} must divide domain.interval [{lo:g}, {hi:g}] "
                f"into a whole number of at least 9 cells, not {cells:.6g}.")
        initial = velocity_profile(self.scene.data["initial"]["velocity"])
        walls = np.abs(initial(np.array([lo, hi])))
        scale = float(np.abs(initial(np.linspace(lo, hi, 1025))).max())
        if walls.max() > WALL_TOLERANCE * max(scale, 1e-300):
            raise SceneError(
                f"the initial velocity must vanish at the walls x = {lo:g} and {hi:g} (it is "
                f"{walls[0]:.3g} and {walls[1]:.3g} there); choose amplitude and wavenumber "
                "so that sin(k lo) = sin(k hi) = 0.")
        adaptation = guard = None
        if get("multiresolution.mode") == "agm":
            adaptation = MapAdaptation(
                monitor=get("multiresolution.agm.monitor"),
                alpha=get("multiresolution.agm.alpha"),
                relaxation_time=get("multiresolution.agm.relaxation_time"),
                flow_fraction=get("multiresolution.agm.flow_fraction"),
                smoothing=get("multiresolution.agm.smoothing"),
                max_ratio=get("multiresolution.agm.max_ratio"))
            guard = MapGuard(get("multiresolution.agm.max_stretch"),
                             get("multiresolution.agm.max_grading"))
        self.viscosity = get("flow.viscosity")
        self.solver = BurgersAGM(
            particles=round(cells) - 1, initial=initial, viscosity=self.viscosity,
            domain=(lo, hi), map_cells=get("multiresolution.agm.cells"),
            adaptation=adaptation, guard=guard or MapGuard(),
            remesh_kernel=get("discretization.remesh_kernel"),
            cfl=get("time.lagrangian_cfl"))
        self._start_counters()
        self._initial_circulation = self.solver.circulation()

    def step(self, dt: float | None = None, until: float | None = None) -> float:
        """Advance one step and return the dt taken: ``dt``, the scene's fixed step or the
        Lagrangian CFL step, shortened so as not to pass ``until``."""
        started = wallclock.perf_counter()
        fixed = self.scene.get("time.dt") if dt is None else dt
        dt = self.solver.step(math.inf if until is None else until, fixed)
        self._record_step(dt, self.solver.particles, started)
        return dt

    def check_finite(self) -> None:
        """Raise NumericalError when u holds NaN or Inf."""
        if not np.all(np.isfinite(self.solver.u)):
            raise NumericalError(f"the velocity holds NaN or Inf at step {self.step_count}, "
                                 f"t = {self.time:.6g}; the run was stopped.")

    # -- evaluation -------------------------------------------------------------------
    def velocity_at(self, points) -> np.ndarray:
        """u (n,) at physical points x (n,) of the interval."""
        return self.solver.velocity_at(points)

    def line_fields(self):
        """(x, fields): the physical positions of the nodes (walls included) and u, u_x
        (eighth order, as ``max_slope``) and x_hat there (the exports write them)."""
        solver = self.solver
        slope = central_difference(solver.u, solver.spacing, 8, walls=True) / solver.jac
        return solver.physical(), {"u": solver.nodal(), "u_x": slope, "x_hat": solver.reference}

    def map_stretch(self) -> float:
        """Largest over smallest physical particle spacing F'(x_hat)."""
        return float(self.solver.jac.max() / self.solver.jac.min())

    def diagnostics(self) -> dict:
        """The 1D diagnostics of the module docstring at the current time."""
        solver = self.solver
        return {
            "time": self.time,
            "step": self.step_count,
            "dt": self.last_dt,
            "particles": solver.particles,
            "circulation": solver.circulation(),
            "wall_flux": solver.boundary_flux,
            "circulation_balance": (solver.circulation() - solver.boundary_flux
                                    - self._initial_circulation),
            "energy": 0.5 * float(np.dot(solver.volumes(), solver.u ** 2)),
            "max_slope": solver.max_slope(),
            "max_velocity": float(solver.u.max()),
            "min_velocity": float(solver.u.min()),
            "min_spacing": float(np.diff(solver.physical()).min()),
            "map_reinitialisations": solver.reinitialisations,
            "map_stretch": self.map_stretch(),
        }

    # -- lifetime and checkpoints (see taichi_mr.io.checkpoint) ---------------------
    def close(self) -> None:
        """Nothing to give back: the state is NumPy arrays."""

    def _save_fields(self, group) -> None:
        """u, the map's node values, the clock, the counters and the wall-flux ledger."""
        solver = self.solver
        group.attrs.update({
            "time": solver.time, "steps": solver.steps,
            "reinitialisations": solver.reinitialisations,
            "wall_flux": solver.boundary_flux, "initial_circulation": self._initial_circulation,
            **self._counters()})
        group.create_dataset("velocity", data=solver.u)
        group.create_dataset("map_coefficients", data=solver.map.coefficients)

    def _load_fields(self, group) -> None:
        """Restore what :meth:`_save_fields` wrote (SceneError if the particles differ)."""
        solver = self.solver
        u = np.array(group["velocity"][()], dtype=np.float64)
        if u.shape != solver.u.shape:
            raise SceneError(f"holds {u.size} Burgers particles, not the {solver.u.size} its "
                             "scene builds.")
        coefficients = np.array(group["map_coefficients"][()], dtype=np.float64)
        solver._set_map(solver.map.with_coefficients(coefficients))
        solver.u = u
        attrs = group.attrs
        solver.time = float(attrs["time"])
        solver.steps = int(attrs["steps"])
        solver.reinitialisations = int(attrs["reinitialisations"])
        solver.boundary_flux = float(attrs["wall_flux"])
        self._initial_circulation = float(attrs["initial_circulation"])
        self._restore_counters(attrs)
