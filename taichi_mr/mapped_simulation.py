"""The remeshed vortex method on a mapped lattice (``multiresolution.mode = "mapped"``).

A :class:`~taichi_mr.multiresolution.mapped.MappedLevelSolver` holds the particles on
a uniform lattice of spacing ``discretization.h`` in the reference box of a static map
x = F(x_hat) (``[multiresolution.map]``: identity, per-axis sinh clustering of a box
about ``domain.origin``, or a polar annulus), so a map that clusters nodes about a
vortex core resolves it with fewer particles. One step: blob velocity (direct sum or
FMM), Heun's RK2 push, remeshing in x_hat, anisotropic PSE (docs/mappings.md).

Choices made here:

- the time step is ``time.dt``, or the Lagrangian CFL step C / max |omega|: max
  |omega| stands for ||grad u||_inf. In 2D the rotation part of grad u is omega / 2,
  and for vortex-dominated flows the strain is of the same size, so the bound is
  about twice the uniform solver's finite-difference norm (a smaller, safer step) and
  costs nothing, where a finite-difference gradient would cost one more velocity
  evaluation per step;
- ``velocity.solver = "auto"`` takes the direct sum up to FMM_CROSSOVER particles and
  the FMM (``velocity.accuracy``) above, re-chosen every step (the crossover measured
  in docs/mappings.md lies between 4096 and 9216 particles);
- ``energy`` is NaN: the mapped level has no streamfunction solve yet;
- the vorticity of the reference lattice is mirrored after every step onto a Taichi
  :class:`MappedLevel`, whose nodes know their physical positions, so that the field
  exports written for a uniform level write the mapped mesh and its values.
"""

from __future__ import annotations

import math
import time as wallclock
from dataclasses import dataclass

import numpy as np

from .diagnostics import aspect_ratio, effective_viscosity
from .errors import NumericalError, SceneError
from .lattice import support
from .lattice.level import Level
from .lattice.mapping import Identity, MappedLattice, Polar, SinhClustering, StretchedCartesian
from .multiresolution.mapped import MappedLevelSolver
from .scenes.initial import total_vorticity
from .simulation import Simulation, SolverClock, register_mode
from .stepping.timestep import lagrangian_dt

FMM_CROSSOVER = 6000
# Largest |omega| on the nodes of a bounded edge of the reference box, relative to the
# peak, that the initial field may have: beyond it vorticity is lost at the edge.
EDGE_TOLERANCE = 1e-6


def build_mapping(scene):
    """The :class:`~taichi_mr.lattice.mapping.Mapping` that ``[multiresolution.map]``
    describes (SceneError from the map when it is not valid)."""
    get = scene.get
    kind = get("multiresolution.map.kind")
    center = get("multiresolution.map.center")
    if kind == "polar":
        return Polar(center, get("multiresolution.map.inner_radius"),
                     get("multiresolution.map.outer_radius"),
                     get("multiresolution.map.logarithmic"))
    origin = np.asarray(get("domain.origin"))
    half = np.asarray(get("multiresolution.map.half_widths"))
    box = np.stack([origin - half, origin + half], axis=1)
    if kind == "identity":
        return Identity(box)
    strength = get("multiresolution.map.strength")
    return StretchedCartesian(box, *(SinhClustering(c, s) for c, s in zip(center, strength)))


@dataclass
class MappedLevel(Level):
    """A Taichi level whose node (i, j) is node (i, j) of a mapped lattice: same index
    range and reference spacing, with ``node_positions`` the physical positions
    F(x_hat) and ``to_index_units`` their inverse."""

    lattice: MappedLattice | None = None

    def node_positions(self, i, j):
        i, j = np.broadcast_arrays(np.asarray(i, dtype=float), np.asarray(j, dtype=float))
        reference = np.stack([self.origin[0] + i * self.h, self.origin[1] + j * self.h], axis=-1)
        x = self.lattice.mapping.forward(reference)
        return x[..., 0], x[..., 1]

    def to_index_units(self, points: np.ndarray) -> np.ndarray:
        return self.lattice.index_coordinates(self.lattice.mapping.inverse(points))


@register_mode("mapped")
class MappedSimulation(SolverClock, Simulation):
    """A simulation of one mapped level (see the module docstring)."""

    def _build_level(self) -> MappedLevel:
        s = self.scene
        mode = s.get("multiresolution.mode")
        if self.periodic:
            raise SceneError(f"multiresolution.mode {mode!r} needs domain.kind = "
                             "'unbounded' (a polar map gives a periodic angle).")
        if s.get("time.scheme") != "rk2":
            raise SceneError(f"multiresolution.mode {mode!r} pushes with Heun's RK2; set "
                             "time.scheme = 'rk2'.")
        if s.get("velocity.solver") not in ("auto", "direct", "fmm"):
            raise SceneError(f"velocity.solver {s.get('velocity.solver')!r} solves on a "
                             f"uniform lattice; multiresolution.mode {mode!r} takes 'auto', "
                             "'direct' or 'fmm'.")
        vortices = self.vortices
        self.solver = self._build_solver_of_level(
            lambda x, y: total_vorticity(vortices, x, y),
            velocity_method="direct", accuracy=s.get("velocity.accuracy"),
            threshold=s.get("discretization.support_threshold"),
            core_ratio=s.get("discretization.pse_core_ratio"),
            remesh_kernel=self.kernel.name, pse_kernel=s.get("discretization.pse_kernel"))
        lattice = self.solver.lattice
        n0, n1 = lattice.shape
        block = next(b for b in (16, 8, 4, 2, 1) if n0 % b == 0 and n1 % b == 0)
        origin = tuple(o + shift * self.h for o, shift in zip(lattice.origin, lattice.shift))
        return MappedLevel(self.h, origin, lattice.shape, block=block,
                           mapping=lattice.mapping, lattice=lattice)

    def _build_solver_of_level(self, vorticity, **options) -> MappedLevelSolver:
        """The level's particle solver for the initial ``vorticity`` (options as in
        :class:`MappedLevelSolver`): here on the static map of the scene."""
        return MappedLevelSolver(build_mapping(self.scene), self.h, self.viscosity,
                                 vorticity, **options)

    def _assemble(self) -> None:
        self._check_edges()
        self._start_counters()
        self._mirror()
        self._initial = self.solver.moments()

    def _check_edges(self) -> None:
        """Refuse an initial field that reaches a bounded edge of the reference box."""
        omega = np.abs(self.solver.omega)
        edges = []
        for axis, periodic in enumerate(self.solver.lattice.periodic):
            if not periodic:
                edges += [np.take(omega, 0, axis), np.take(omega, -1, axis)]
        edge = max(float(e.max()) for e in edges) if edges else 0.0
        if not edge <= EDGE_TOLERANCE * float(omega.max()):
            raise SceneError(
                f"the initial vorticity reaches the edge of the mapped region ({edge:.2e} "
                f"on its boundary nodes, more than {EDGE_TOLERANCE:g} of the peak); enlarge "
                "multiresolution.map.half_widths, or choose a polar annulus that holds "
                "the vortices (not around their centre).")

    def _mirror(self) -> None:
        """Copy the nodal vorticity onto the Taichi level (exports read it there)."""
        self.level.lattice = self.solver.lattice
        self.level.mapping = self.solver.lattice.mapping
        self.level.storage.clear()
        support.write_dense(self.level, self.solver.omega, 0, 0, threshold=0.0)

    @property
    def diffusion(self):
        """The solver's anisotropic PSE (None when inviscid)."""
        return self.solver.diffusion

    # -- stepping -------------------------------------------------------------------
    def _gradient_bound(self) -> float:
        """max |omega|, the stand-in for ||grad u||_inf (see the module docstring)."""
        return float(np.abs(self.solver.omega).max())

    def _particle_count(self) -> int:
        return int(np.count_nonzero(self.solver.omega))

    def _choose_velocity_method(self) -> None:
        choice = self.scene.get("velocity.solver")
        if choice == "auto":
            choice = "fmm" if self._particle_count() > FMM_CROSSOVER else "direct"
        self.solver.velocity_method = choice

    def stable_dt(self) -> float:
        """The step the scene asks for now: fixed dt, or C / max |omega|."""
        fixed = self.scene.get("time.dt")
        if fixed is not None:
            return fixed
        return lagrangian_dt(self._gradient_bound(), self.scene.get("time.lagrangian_cfl"))

    def step(self, dt: float | None = None, until: float | None = None) -> float:
        """Advance one step and return the dt taken (``dt`` and ``until`` as in
        :meth:`Simulation.step`)."""
        started = wallclock.perf_counter()
        dt = self._choose_dt(self._gradient_bound(), dt, until)
        self._choose_velocity_method()
        with self.timers("step"):
            self.solver.step(dt)
        with self.timers("support"):
            self._mirror()
        self._record_step(dt, self._particle_count(), started)
        return dt

    def check_finite(self) -> None:
        """Raise NumericalError when the nodal vorticity holds NaN or Inf."""
        if not np.all(np.isfinite(self.solver.omega)):
            raise NumericalError(
                f"the vorticity field holds NaN or Inf at step {self.step_count}, "
                f"t = {self.time:.6g}; the run was stopped.")

    # -- evaluation ---------------------------------------------------------------------
    def vorticity_at(self, points) -> np.ndarray:
        """Vorticity at physical points (n, 2): x_hat = G(x), then M2P in x_hat (0
        outside the mapped region)."""
        return self.solver.vorticity_at(points)

    def velocity_at(self, points) -> np.ndarray:
        """Velocity (n, 2) of the particles' blobs at physical points."""
        self._choose_velocity_method()
        return self.solver.velocity_at(points)

    def particles(self):
        """(physical positions (n, 2), circulations (n,)) of the nonzero particles."""
        return self.solver.particles()

    def lattice_vorticity(self):
        """(x, y, omega): physical positions and vorticity of the mapped lattice's nodes
        (curvilinear: arrays of the reference lattice's shape)."""
        nodes = self.solver.nodes
        return nodes[..., 0], nodes[..., 1], self.solver.omega

    def lattice_lines(self, every: int = 4) -> list:
        """(x, y) polylines of every ``every``-th line of the particle lattice in
        physical space, both families (figures draw them over the vorticity)."""
        nodes = self.solver.nodes
        rows = [(nodes[i, :, 0], nodes[i, :, 1]) for i in range(0, nodes.shape[0], every)]
        return rows + [(nodes[:, j, 0], nodes[:, j, 1])
                       for j in range(0, nodes.shape[1], every)]

    def diagnostics(self) -> dict:
        """The diagnostics of DESIGN.md section 5 (energy NaN, see the module)."""
        m = self.solver.moments()
        out = {
            "time": self.time,
            "step": self.step_count,
            "dt": self.last_dt,
            "particles": m["particles"],
            "circulation": m["circulation"],
            "linear_impulse_x": m["linear_impulse_x"],
            "linear_impulse_y": m["linear_impulse_y"],
            "angular_impulse": m["angular_impulse"],
            "enstrophy": m["enstrophy"],
            "energy": math.nan,
            "max_vorticity": m["max_vorticity"],
            "min_vorticity": m["min_vorticity"],
            "released_circulation": self.solver.lost_circulation,
            "diffusion_substeps": self.diffusion.last_substeps if self.diffusion else 0,
        }
        if any(v.kind == "elliptical" for v in self.vortices):
            initial = self._initial
            out["aspect_ratio"] = aspect_ratio(m["J20"], m["J11"], m["J02"])
            out["effective_viscosity"] = effective_viscosity(
                m["J20"] + m["J02"], initial["J20"] + initial["J02"], m["circulation"],
                self.time)
        return out

    # -- checkpoints (see taichi_mr.io.checkpoint) ----------------------------------------
    def _save_fields(self, group) -> None:
        """The reference-lattice vorticity, the clock, the counters, the initial moments."""
        solver = self.solver
        group.attrs.update({
            "time": solver.time, "steps": solver.steps,
            "lost_circulation": solver.lost_circulation,
            "diffusion_substeps": self.diffusion.last_substeps if self.diffusion else 0,
            **self._counters()})
        group.create_group("initial").attrs.update(self._initial)
        group.create_dataset("reference_vorticity", data=solver.omega)

    def _load_fields(self, group) -> None:
        """Restore what :meth:`_save_fields` wrote (SceneError if the lattice differs)."""
        solver = self.solver
        values = np.array(group["reference_vorticity"][()], dtype=np.float64)
        if values.shape != solver.lattice.shape:
            raise SceneError(f"holds a mapped lattice of shape {values.shape}, not the "
                             f"{solver.lattice.shape} its scene builds.")
        attrs = group.attrs
        solver.omega = values
        solver.time = float(attrs["time"])
        solver.steps = int(attrs["steps"])
        solver.lost_circulation = float(attrs["lost_circulation"])
        self._restore_counters(attrs)
        if self.diffusion is not None:
            self.diffusion.last_substeps = int(attrs["diffusion_substeps"])
        self._initial = {k: v.item() for k, v in group["initial"].attrs.items()}
        self._mirror()
