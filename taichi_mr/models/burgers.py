"""Viscous Burgers in 1D (``flow.equation = "burgers"``): the AGM's classic test as a scene.

u_t + u u_x = nu u_xx on ``domain.interval`` with walls (u = 0) at both ends, from
the ``[initial.velocity]`` profile, by the remeshed Lagrangian particles of
:class:`~taichi_mr.multiresolution.burgers.BurgersAGM` (docs/agm.md, "1D"):

- ``multiresolution.mode = "agm"``: particles uniform in the reference coordinate of a
  cubic B-spline map of ``multiresolution.agm.cells`` cells whose nodes follow the
  flow and relax towards equidistribution of the ``[multiresolution.agm]`` monitor; the
  guard's ``max_stretch`` and ``max_grading`` bound the map (``max_aspect`` is a 2D
  bound); a map that would cross them is re-initialised;
- ``multiresolution.mode = "uniform"``: the same particles on the identity map (of
  IDENTITY_MAP_CELLS cells, which any cubic B-spline lattice reproduces exactly).

The particles live in NumPy arrays; the map is evaluated by the Taichi kernel of
:mod:`taichi_mr.kernels.bspline` on the CPU in f64 (the scene must keep
``backend.arch = "cpu"`` and ``backend.precision = "f64"``).

``discretization.h`` is the reference spacing: (hi - lo) / h cells, one particle on
each interior node. ``discretization.remesh_kernel`` remeshes, the diffusion is the
fourth-order mapped PSE (the ``pse_*`` keys are 2D ones), the rate that bounds the
step is max(|u_x|, |d_hat w|) (the step at most tau / 2 on an adaptive map). Whether
the map must be re-initialised is decided at the start of a step for the step the
scene asks for (``time.dt`` or the CFL step), before a last step is shortened to the
end time.

Diagnostics: ``circulation`` (the integral of u), ``wall_flux`` (what the walls took
out of it), ``circulation_balance`` (circulation - wall_flux - its initial value: zero
to round-off through remeshing, adaptation and re-initialisation), ``energy``
(1/2 the integral of u^2), ``max_slope`` (max |u_x|), ``max_velocity``,
``min_velocity``, ``min_spacing`` (the smallest physical particle spacing),
``map_reinitialisations`` and ``map_stretch``. Exports: ``fields_<step>.vtu`` polylines
listed in ``fields.pvd`` and ``velocity.png`` (see docs/outputs.md).
"""

from __future__ import annotations

import numpy as np

from ..errors import SceneError
from ..multiresolution.adaptive_map import MapGuard
from ..multiresolution.burgers import BurgersAGM, central_difference
from ..scenes.initial import velocity_profile
from ..timing import StageTimers
from .agm import map_adaptation

WALL_TOLERANCE = 1e-9
IDENTITY_MAP_CELLS = 4


def initial_velocity(scene, lo: float, hi: float):
    """The ``[initial.velocity]`` profile (SceneError unless it vanishes at the walls)."""
    initial = velocity_profile(scene.data["initial"]["velocity"])
    walls = np.abs(initial(np.array([lo, hi])))
    scale = float(np.abs(initial(np.linspace(lo, hi, 1025))).max())
    if walls.max() > WALL_TOLERANCE * max(scale, 1e-300):
        raise SceneError(
            f"the initial velocity must vanish at the walls x = {lo:g} and {hi:g} (it is "
            f"{walls[0]:.3g} and {walls[1]:.3g} there); choose amplitude and wavenumber "
            "so that sin(k lo) = sin(k hi) = 0.")
    return initial


class BurgersModel:
    """The particles of a 1D viscous Burgers run (see the module docstring)."""

    dimension = 1
    field_name = "velocity"
    rate_source = "field"

    def __init__(self, scene, clock):
        get = scene.get
        self.clock = clock
        self.timers = StageTimers()
        lo, hi = get("domain.interval")
        h = get("discretization.h")
        cells = (hi - lo) / h
        if abs(cells - round(cells)) > 1e-9 * cells or round(cells) < 9:
            raise SceneError(
                f"discretization.h = {h:g} must divide domain.interval [{lo:g}, {hi:g}] "
                f"into a whole number of at least 9 cells, not {cells:.6g}.")
        initial = initial_velocity(scene, lo, hi)
        adaptation, guard, map_cells = None, MapGuard(), IDENTITY_MAP_CELLS
        if get("multiresolution.mode") == "agm":
            adaptation = map_adaptation(scene)
            guard = MapGuard(get("multiresolution.agm.max_stretch"),
                             get("multiresolution.agm.max_grading"))
            map_cells = get("multiresolution.agm.cells")
        self.viscosity = get("flow.viscosity")
        self.fixed = get("time.dt")
        self.solver = BurgersAGM(
            particles=round(cells) - 1, initial=initial, viscosity=self.viscosity,
            domain=(lo, hi), map_cells=map_cells, adaptation=adaptation, guard=guard,
            remesh_kernel=get("discretization.remesh_kernel"),
            cfl=get("time.lagrangian_cfl"))
        self.initial_circulation = self.solver.circulation()

    @property
    def max_step(self) -> float:
        """The longest step the map allows (tau / 2 on an adaptive map)."""
        return self.solver.max_step

    def rate(self) -> float:
        """max(|u_x|, |d_hat w|) for the step now beginning (the map re-initialised
        first where that step would break its guard)."""
        return self.solver.prepare(self.fixed)

    def advance(self, dt: float) -> None:
        """Diffuse, push and remesh the particles (and move the map) over dt."""
        with self.timers("step"):
            self.solver.advance(dt)
        self.solver.time += dt
        self.solver.steps += 1

    # -- evaluation -------------------------------------------------------------------
    def particle_count(self) -> int:
        """The interior particles."""
        return self.solver.particles

    def is_finite(self) -> bool:
        """Whether u is finite."""
        return bool(np.all(np.isfinite(self.solver.u)))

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

    def diagnostics(self, energy: bool = True) -> dict:
        """The 1D diagnostics of the module docstring (the energy, a sum over the
        particles, whatever ``energy`` asks)."""
        solver = self.solver
        return {
            "particles": solver.particles,
            "circulation": solver.circulation(),
            "wall_flux": solver.boundary_flux,
            "circulation_balance": (solver.circulation() - solver.boundary_flux
                                    - self.initial_circulation),
            "energy": 0.5 * float(np.dot(solver.volumes(), solver.u ** 2)),
            "max_slope": solver.max_slope(),
            "max_velocity": float(solver.u.max()),
            "min_velocity": float(solver.u.min()),
            "min_spacing": float(np.diff(solver.physical()).min()),
            "map_reinitialisations": solver.reinitialisations,
            "map_stretch": self.map_stretch(),
        }

    # -- state ------------------------------------------------------------------------
    def state(self) -> dict:
        """u, the map's node values, the solver's clock and the wall-flux ledger."""
        solver = self.solver
        return {"time": solver.time, "steps": solver.steps,
                "reinitialisations": solver.reinitialisations,
                "wall_flux": solver.boundary_flux,
                "initial_circulation": self.initial_circulation,
                "velocity": solver.u, "map_coefficients": solver.map.coefficients}

    def restore(self, state: dict) -> None:
        """Take the state :meth:`state` gave (SceneError if the particles differ)."""
        solver = self.solver
        u = np.array(state["velocity"], dtype=np.float64)
        if u.shape != solver.u.shape:
            raise SceneError(f"holds {u.size} Burgers particles, not the {solver.u.size} its "
                             "scene builds.")
        solver.set_map(solver.map.with_coefficients(
            np.array(state["map_coefficients"], dtype=np.float64)))
        solver.u = u
        solver.time = float(state["time"])
        solver.steps = int(state["steps"])
        solver.reinitialisations = int(state["reinitialisations"])
        solver.boundary_flux = float(state["wall_flux"])
        self.initial_circulation = float(state["initial_circulation"])

    def close(self) -> None:
        """Nothing to give back: the state is NumPy arrays."""
