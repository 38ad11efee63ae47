"""The remeshed vortex method on a mapped lattice (``multiresolution.mode = "mapped"``).

A :class:`~taichi_mr.multiresolution.mapped.MappedLevelSolver` holds the particles on
a uniform lattice of spacing ``discretization.h`` in the reference box of a static map
x = F(x_hat) (``[multiresolution.map]``: identity, per-axis sinh clustering of a box
about ``domain.origin``, or a polar annulus), so a map that clusters nodes about a
vortex core resolves it with fewer particles. One step: blob velocity (direct sum or
FMM), Heun's RK2 push, remeshing in x_hat, anisotropic PSE (docs/mappings.md).

Choices made here:

- the rate that bounds the time step is max |omega|, the stand-in for
  ||grad u||_inf. In 2D the rotation part of grad u is omega / 2, and for
  vortex-dominated flows the strain is of the same size, so the bound is about twice
  the uniform solver's finite-difference norm (a smaller, safer step) and costs
  nothing, where a finite-difference gradient would cost one more velocity evaluation
  per step;
- ``velocity.solver = "auto"`` takes the direct sum up to FMM_CROSSOVER particles and
  the FMM (``velocity.accuracy``) above, re-chosen every step (the crossover measured
  in docs/mappings.md lies between 4096 and 9216 particles);
- ``energy`` is NaN: the mapped level has no streamfunction solve yet;
- the field exports write the whole mapped lattice (:class:`MappedGrid`, its nodes at
  their physical positions, the vorticity read from the solver's arrays): the model
  keeps no Taichi lattice beside the solver's.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import SceneError
from ..lattice.mapping import Identity, Polar, SinhClustering, StretchedCartesian
from ..multiresolution.mapped import MappedLevelSolver
from ..scenes.initial import total_vorticity
from ..scenes.schema import FEATURES
from .protocol import ExportGrid
from .vorticity import VorticityModel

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


class MappedGrid:
    """The mapped lattice as the field exports see it (see :class:`ExportGrid`): the
    solver's physical nodes as they are when asked (an XDMF series writes its mesh
    once, when it starts a file)."""

    periodic = False

    def __init__(self, solver):
        self.solver = solver
        n0, n1 = solver.lattice.shape
        self.shape = (n0, n1)
        self.block = next(b for b in (16, 8, 4, 2, 1) if n0 % b == 0 and n1 % b == 0)

    def node_positions(self, i, j):
        """Physical coordinates of nodes (i, j) (integer arrays broadcast)."""
        nodes = self.solver.nodes
        i, j = np.broadcast_arrays(np.asarray(i), np.asarray(j))
        return nodes[i, j, 0], nodes[i, j, 1]


def check_mapped_scene(scene) -> None:
    """SceneError unless the scene's choices are ones a mapped level supports."""
    mode = scene.get("multiresolution.mode")
    if scene.get("domain.kind") == "periodic":
        raise SceneError(f"multiresolution.mode {mode!r} needs domain.kind = "
                         "'unbounded' (a polar map gives a periodic angle).")
    if scene.get("velocity.solver") not in ("auto", "direct", "fmm"):
        raise SceneError(f"velocity.solver {scene.get('velocity.solver')!r} solves on a "
                         f"uniform lattice; multiresolution.mode {mode!r} takes 'auto', "
                         "'direct' or 'fmm'.")


def check_resolved(entries: list, x: np.ndarray, y: np.ndarray) -> None:
    """Refuse (SceneError) an initial vortex (``[[initial.vortex]]`` entries) whose
    smallest length is below the finest physical spacing of the lattice nodes (x, y):
    the lattice would not resolve it (the bound uniform levels put on h)."""
    finest = min(float(np.hypot(np.diff(x, axis=a), np.diff(y, axis=a)).min())
                 for a in (0, 1))
    for n, entry in enumerate(entries):
        name, length = FEATURES[entry["kind"]]
        if length(entry) < finest:
            raise SceneError(
                f"initial.vortex[{n}]'s {name} ({length(entry):g}) is below the finest "
                f"spacing of the mapped lattice ({finest:.3g}); the lattice would not "
                "resolve it.")


class MappedModel(VorticityModel):
    """The particles of one mapped level and their step (see the module docstring)."""

    def __init__(self, scene, clock):
        super().__init__(scene, clock)
        check_mapped_scene(scene)
        self.velocity_choice = scene.get("velocity.solver")
        vortices = self.vortices

        def initial(x, y):
            check_resolved(scene.vortices, x, y)
            return total_vorticity(vortices, x, y)

        self.solver = self._build_solver(
            scene, initial,
            velocity_method="direct", accuracy=scene.get("velocity.accuracy"),
            threshold=self.threshold,
            core_ratio=scene.get("discretization.pse_core_ratio"),
            remesh_kernel=self.kernel.name, pse_kernel=scene.get("discretization.pse_kernel"),
            pse_integrator=scene.get("discretization.pse_integrator"))
        self.grid = MappedGrid(self.solver)
        self._check_edges()
        self.initial = self.solver.moments()

    def _build_solver(self, scene, vorticity, **options) -> MappedLevelSolver:
        """The level's particle solver for the initial ``vorticity`` (options as in
        :class:`MappedLevelSolver`): here on the static map of the scene."""
        return MappedLevelSolver(build_mapping(scene), self.h, self.viscosity, vorticity,
                                 **options)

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

    @property
    def diffusion(self):
        """The solver's anisotropic PSE (None when inviscid)."""
        return self.solver.diffusion

    # -- the step -----------------------------------------------------------------------
    def rate(self) -> float:
        """max |omega|, the stand-in for ||grad u||_inf (see the module docstring)."""
        return float(np.abs(self.solver.omega).max())

    def _choose_velocity_method(self) -> None:
        choice = self.velocity_choice
        if choice == "auto":
            choice = "fmm" if self.particle_count() > FMM_CROSSOVER else "direct"
        self.solver.velocity_method = choice

    def advance(self, dt: float) -> None:
        """Push, remesh and diffuse the particles over dt."""
        self._choose_velocity_method()
        with self.timers("step"):
            self.solver.step(dt)

    # -- evaluation ---------------------------------------------------------------------
    def particle_count(self) -> int:
        """Particles with nonzero vorticity."""
        return int(np.count_nonzero(self.solver.omega))

    def is_finite(self) -> bool:
        """Whether the nodal vorticity is finite."""
        return bool(np.all(np.isfinite(self.solver.omega)))

    def diagnostics(self, energy: bool = True) -> dict:
        """The vorticity diagnostics (energy NaN whatever ``energy`` asks, see the module
        docstring)."""
        return self._diagnostics(self.solver.moments(), math.nan,
                                 self.solver.lost_circulation,
                                 self.diffusion.last_substeps if self.diffusion else 0)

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

    def export_grids(self) -> list:
        """One grid: the whole mapped lattice, its nodes at their physical positions."""
        return [ExportGrid("", self.grid, lambda: (0, 0, *self.grid.shape),
                           lambda box: self.solver.omega[box[0]:box[0] + box[2],
                                                         box[1]:box[1] + box[3]])]

    def support_box(self):
        """(0, 0, n0, n1): the whole mapped lattice."""
        return (0, 0, *self.grid.shape)

    # -- state ----------------------------------------------------------------------------
    def state(self) -> dict:
        """The reference-lattice vorticity, the solver's clock and ledger, the initial
        moments."""
        solver = self.solver
        return {"time": solver.time, "steps": solver.steps,
                "lost_circulation": solver.lost_circulation,
                "diffusion_substeps": self.diffusion.last_substeps if self.diffusion else 0,
                "initial": dict(self.initial), "reference_vorticity": solver.omega}

    def restore(self, state: dict) -> None:
        """Take the state :meth:`state` gave (SceneError if the lattice differs)."""
        solver = self.solver
        values = np.array(state["reference_vorticity"], dtype=np.float64)
        if values.shape != solver.lattice.shape:
            raise SceneError(f"holds a mapped lattice of shape {values.shape}, not the "
                             f"{solver.lattice.shape} its scene builds.")
        solver.omega = values
        solver.time = float(state["time"])
        solver.steps = int(state["steps"])
        solver.lost_circulation = float(state["lost_circulation"])
        if self.diffusion is not None:
            self.diffusion.last_substeps = int(state["diffusion_substeps"])
        self.initial = dict(state["initial"])

    def close(self) -> None:
        """Nothing to give back: the particles live in the solver's NumPy arrays."""
