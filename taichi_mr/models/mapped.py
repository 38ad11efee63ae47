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
- the vorticity of the reference lattice is mirrored after every step onto a Taichi
  :class:`MappedLevel`, whose nodes know their physical positions, so that the field
  exports written for a uniform level write the mapped mesh and its values.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import SceneError
from ..lattice import support
from ..lattice.level import Level
from ..lattice.mapping import Identity, MappedLattice, Polar, SinhClustering, StretchedCartesian
from ..multiresolution.mapped import MappedLevelSolver
from ..scenes.initial import total_vorticity
from .uniform import support_box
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


def check_mapped_scene(scene) -> None:
    """SceneError unless the scene's choices are ones a mapped level supports."""
    mode = scene.get("multiresolution.mode")
    if scene.get("domain.kind") == "periodic":
        raise SceneError(f"multiresolution.mode {mode!r} needs domain.kind = "
                         "'unbounded' (a polar map gives a periodic angle).")
    if scene.get("time.scheme") != "rk2":
        raise SceneError(f"multiresolution.mode {mode!r} pushes with Heun's RK2; set "
                         "time.scheme = 'rk2'.")
    if scene.get("velocity.solver") not in ("auto", "direct", "fmm"):
        raise SceneError(f"velocity.solver {scene.get('velocity.solver')!r} solves on a "
                         f"uniform lattice; multiresolution.mode {mode!r} takes 'auto', "
                         "'direct' or 'fmm'.")


class MappedModel(VorticityModel):
    """The particles of one mapped level and their step (see the module docstring)."""

    def __init__(self, scene, clock):
        super().__init__(scene, clock)
        check_mapped_scene(scene)
        self.velocity_choice = scene.get("velocity.solver")
        vortices = self.vortices
        self.solver = self._build_solver(
            scene, lambda x, y: total_vorticity(vortices, x, y),
            velocity_method="direct", accuracy=scene.get("velocity.accuracy"),
            threshold=self.threshold,
            core_ratio=scene.get("discretization.pse_core_ratio"),
            remesh_kernel=self.kernel.name, pse_kernel=scene.get("discretization.pse_kernel"))
        lattice = self.solver.lattice
        n0, n1 = lattice.shape
        block = next(b for b in (16, 8, 4, 2, 1) if n0 % b == 0 and n1 % b == 0)
        origin = tuple(o + shift * self.h for o, shift in zip(lattice.origin, lattice.shift))
        self.level = MappedLevel(self.h, origin, lattice.shape, block=block,
                                 mapping=lattice.mapping, lattice=lattice)
        try:
            self._check_edges()
            self._mirror()
            self.initial = self.solver.moments()
        except BaseException:
            self.close()
            raise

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
        with self.timers("support"):
            self._mirror()

    # -- evaluation ---------------------------------------------------------------------
    def particle_count(self) -> int:
        """Particles with nonzero vorticity."""
        return int(np.count_nonzero(self.solver.omega))

    def is_finite(self) -> bool:
        """Whether the nodal vorticity is finite."""
        return bool(np.all(np.isfinite(self.solver.omega)))

    def diagnostics(self) -> dict:
        """The vorticity diagnostics (energy NaN, see the module docstring)."""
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
        """One grid: the mapped lattice's nodes, at their physical positions."""
        return [("", self.level, lambda box: support.read_dense(self.level, *box))]

    def support_box(self):
        """(i0, j0, nx, ny) of the mirror level's nodes around its support."""
        return support_box(self.level, 0)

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
        self._mirror()

    def close(self) -> None:
        """Give the mirror level's storage back."""
        if self.level is not None:
            self.level.close()
            self.level = None
