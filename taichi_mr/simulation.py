"""The simulation: assembles what a scene needs, steps it, runs it on schedules.

One step of the remeshed vortex method on a level (seed Sec. 2):

1. velocity at the particles for every Runge-Kutta stage: the particles are
   deposited (P2M) onto a dense box around the support, the box's Poisson problem is
   solved by FFT, and the velocity is interpolated back (M2P); at the first stage the
   particles sit on the nodes, and both transfers are copies (no stencils);
2. the push: displacement = dt * sum_s b_s k_s;
3. remeshing of the circulation onto the lattice (activating the blocks it reaches);
4. PSE diffusion (only when the viscosity is positive);
5. release of blocks whose vorticity fell below the support threshold, with a ledger
   of what they carried.

Only the pieces a scene needs are built: no diffusion operator when nu = 0.
"""

from __future__ import annotations

import math
import time as wallclock
from dataclasses import dataclass
from typing import Callable

import numpy as np

from . import backend
from .diagnostics import aspect_ratio, effective_viscosity, level_moments
from .errors import CapacityError, NumericalError, SceneError
from .kernels.remeshing import get_remesh_kernel
from .lattice import support
from .lattice.boxes import KeptBox
from .lattice.level import Level
from .operators.advection import displace, velocity_bounds
from .operators.diffusion import IsotropicPSE
from .operators.transfer import interpolate_vorticity, transfer_kernels
from .scenes.initial import build_vortices, total_vorticity
from .scenes.schema import Scene
from .stepping.runge_kutta import get_runge_kutta
from .stepping.timestep import check_lagrangian_cfl, lagrangian_dt
from .timing import StageTimers
from .velocity.freespace import FreeSpaceSolver, box_size
from .velocity.nbody import biot_savart
from .velocity.periodic import PeriodicSolver

MARGIN_BLOCKS = 1


@dataclass
class Callback:
    """A function of the simulation, called after every ``every``-th step."""

    function: Callable
    every: int = 1


def as_scene(scene) -> Scene:
    """A Scene from a Scene, a plain dict, or a built-in name / TOML path."""
    if isinstance(scene, Scene):
        return scene
    if isinstance(scene, dict):
        return Scene.from_dict(scene)
    if isinstance(scene, str):
        from .scenes.loader import load_scene
        return load_scene(scene)
    raise SceneError(f"a scene must be a Scene, a dict or a name, not {type(scene).__name__}.")


MODES: dict = {}


def register_mode(name: str, equation: str = "vorticity"):
    """Class decorator: the Simulation subclass that runs ``multiresolution.mode = name``
    for ``flow.equation = equation``."""
    def register(cls):
        MODES[equation, name] = cls
        return cls
    return register


class Simulation:
    """A remeshed vortex particle simulation of one scene.

    ``Simulation(scene)`` builds the class registered for the scene's
    ``flow.equation`` and ``multiresolution.mode``: this class itself for the vorticity
    equation in mode ``uniform``, a subclass otherwise.
    """

    #: Space dimension of the particles (exports and figures follow it).
    dimension = 2

    def __new__(cls, scene=None, *args, **kwargs):
        if cls is Simulation and scene is not None:
            scene = as_scene(scene)
            key = (scene.get("flow.equation"), scene.get("multiresolution.mode"))
            if key not in MODES:
                modes = sorted(mode for equation, mode in MODES if equation == key[0])
                raise SceneError(
                    f"multiresolution.mode {key[1]!r} is not available for flow.equation "
                    f"{key[0]!r} in this version of taichi_mr; use one of {modes}.")
            cls = MODES[key]
        return super().__new__(cls)

    def __init__(self, scene):
        self.scene = as_scene(scene)
        s = self.scene
        backend.init(s.get("backend.arch"), s.get("backend.precision"))
        self.viscosity = s.get("flow.viscosity")
        self.h = s.get("discretization.h")
        self.kernel = get_remesh_kernel(s.get("discretization.remesh_kernel"))
        self.stepper = get_runge_kutta(s.get("time.scheme"))
        self.vortices = build_vortices(s.vortices)
        self.periodic = s.get("domain.kind") == "periodic"
        self._closed = True
        self.level = self._build_level()
        self._closed = False
        try:
            self._assemble()
        except BaseException:
            self.close()        # a refused scene gives its pooled lattice back
            raise

    def _assemble(self) -> None:
        """Everything after the lattice: operators, counters, the initial field."""
        s = self.scene
        self.transfer = transfer_kernels(self.kernel.name, self.periodic)
        self._remesh_box = KeptBox(backend.real_dtype())
        self.solver = self._build_solver()
        self.diffusion = None
        if self.viscosity > 0:
            self.diffusion = IsotropicPSE(
                self.level, self.viscosity, s.get("discretization.pse_kernel"),
                s.get("discretization.pse_core_ratio"), self.stepper)
        self.margin = MARGIN_BLOCKS * self.level.block
        self._largest_displacement = 0.0
        self._start_clock()
        self._initialize()
        self._initial = self._moments()

    def _start_clock(self) -> None:
        """Time, step and cost counters at zero, an empty released-vorticity ledger."""
        self.time = 0.0
        self.step_count = 0
        self.released = {"circulation": 0.0, "moment_x": 0.0, "moment_y": 0.0,
                         "second_moment": 0.0, "blocks": 0}
        self._start_counters()

    def _start_counters(self) -> None:
        """The cost counters at zero: last dt, wall time, stage timers, particle-steps."""
        self.last_dt = 0.0
        self.wall_time = 0.0
        self.timers = StageTimers()
        self.particle_steps = 0
        self.peak_particles = 0

    def _counters(self) -> dict:
        """The cost counters a checkpoint keeps (see :meth:`_restore_counters`)."""
        return {"last_dt": self.last_dt, "wall_time": self.wall_time,
                "particle_steps": self.particle_steps, "peak_particles": self.peak_particles}

    def _restore_counters(self, attrs) -> None:
        """Set the cost counters from a checkpoint's attributes."""
        self.last_dt = float(attrs["last_dt"])
        self.wall_time = float(attrs["wall_time"])
        self.particle_steps = int(attrs["particle_steps"])
        self.peak_particles = int(attrs["peak_particles"])

    # -- assembly -------------------------------------------------------------
    def _build_level(self) -> Level:
        s = self.scene
        h = self.h
        if self.periodic:
            size = s.get("domain.size")
            shape = []
            for length in size:
                n = length / h
                if abs(n - round(n)) > 1e-9 * n or round(n) < 8:
                    raise SceneError(
                        f"domain.size {length:g} must be a whole number (>= 8) of "
                        f"discretization.h = {h:g}.")
                shape.append(int(round(n)))
            block = next(b for b in (16, 8, 4, 2, 1) if shape[0] % b == 0 and shape[1] % b == 0)
            return Level(h, tuple(s.get("domain.origin")), tuple(shape), periodic=True,
                         block=block)
        block = s.get("discretization.block")
        capacity = int(math.ceil(s.get("domain.capacity") / block) * block)
        center = s.get("domain.origin")
        origin = (center[0] - capacity // 2 * h, center[1] - capacity // 2 * h)
        return Level(h, origin, (capacity, capacity), periodic=False, block=block)

    def _build_solver(self):
        name = self.scene.get("velocity.solver")
        workers = backend.default_threads()
        if name == "auto":
            name = "periodic" if self.periodic else "freespace"
        if name == "periodic" and not self.periodic:
            raise SceneError("velocity.solver 'periodic' needs domain.kind = 'periodic'.")
        if name in ("freespace", "direct") and self.periodic:
            raise SceneError(f"velocity.solver {name!r} needs domain.kind = 'unbounded'.")
        if name == "direct":
            raise SceneError("velocity.solver 'direct' is a reference for velocity_at(); "
                             "choose 'freespace' to run a simulation.")
        if name not in ("freespace", "periodic"):
            raise SceneError(f"velocity.solver {name!r} is not a solver of a uniform level "
                             "(it serves multiresolution.mode 'amr' for 'schwarz', 'mapped' "
                             "and 'agm' for 'fmm'); choose 'auto', 'freespace' or "
                             "'periodic'.")
        if name == "periodic":
            return PeriodicSolver(self.h, workers)
        return FreeSpaceSolver(self.h, workers, cache_size=8)

    def _initialize(self) -> None:
        level = self.level
        if self.periodic:
            nx, ny = level.shape
            i = np.arange(nx + 1)
            j = np.arange(ny + 1)
            x, y = level.node_positions(i[:, None], j[None, :])
            values = total_vorticity(self.vortices, x, y)
            scale = max(np.abs(values).max(), 1e-300)
            gap = max(np.abs(values[-1, :] - values[0, :]).max(),
                      np.abs(values[:, -1] - values[:, 0]).max())
            if gap > 1e-10 * scale:
                raise SceneError(
                    "the initial vorticity is not periodic in the domain box (it differs "
                    f"by {gap / scale:.1e} of its peak across the box edges); choose a "
                    "periodic initial condition or a larger box.")
            support.activate_all_blocks(level)
            support.write_dense(level, values[:nx, :ny], 0, 0, threshold=-1.0)
            return
        lows, highs = [], []
        for n, vortex in enumerate(self.vortices):
            extent = vortex.extent()
            if extent is None:
                raise SceneError(
                    f"initial.vortex[{n}] of kind {vortex.kind!r} fills space and needs "
                    "domain.kind = 'periodic'.")
            c = np.asarray(vortex.center)
            lows.append(c - extent)
            highs.append(c + extent)
        low = level.to_index_units(np.min(lows, axis=0)[None])[0]
        high = level.to_index_units(np.max(highs, axis=0)[None])[0]
        if not (low.min() >= 0 and high.max() <= max(level.shape)):   # also catches inf/NaN
            raise CapacityError(
                "the initial vorticity does not fit the lattice's index range "
                f"(domain.capacity = {level.shape[0]} nodes per axis, h = {self.h:g}); "
                "raise domain.capacity or shrink the vortices.")
        i0, j0 = np.floor(low).astype(int) - 1
        i1, j1 = np.ceil(high).astype(int) + 2
        self._check_capacity((i0, j0, i1, j1))
        x, y = level.node_positions(np.arange(i0, i1)[:, None], np.arange(j0, j1)[None, :])
        values = total_vorticity(self.vortices, x, y)
        support.write_dense(level, values, int(i0), int(j0), threshold=0.0)
        self._release()
        self.released = dict.fromkeys(self.released, 0.0)

    # -- geometry of the velocity box ---------------------------------------------
    def _check_capacity(self, bounds) -> None:
        i0, j0, i1, j1 = bounds
        m = self.margin
        nx, ny = self.level.shape
        if i0 - m < 0 or j0 - m < 0 or i1 + m > nx or j1 + m > ny:
            raise CapacityError(
                f"the vorticity reached the edge of the lattice's index range "
                f"(domain.capacity = {nx} nodes per axis, h = {self.h:g}); raise "
                "domain.capacity.")

    def _box(self, extra=None):
        """(i0, j0, nx, ny) of the dense box holding the support (and ``extra``)."""
        level = self.level
        if self.periodic:
            return 0, 0, level.shape[0], level.shape[1]
        bounds = support.active_node_bounds(level)
        if bounds is None:
            c = level.shape[0] // 2
            bounds = (c, c, c + level.block, c + level.block)
        self._check_capacity(bounds)
        i0, j0, i1, j1 = bounds
        if extra is not None:
            i0, j0 = min(i0, extra[0]), min(j0, extra[1])
            i1, j1 = max(i1, extra[2]), max(j1, extra[3])
        m = self.margin
        nx = box_size(i1 - i0 + 2 * m)
        ny = box_size(j1 - j0 + 2 * m)
        return (i0 - m - (nx - (i1 - i0 + 2 * m)) // 2,
                j0 - m - (ny - (j1 - j0 + 2 * m)) // 2, nx, ny)

    def _max_displacement(self) -> float:
        if self.periodic:
            return min(self.level.shape) / 4
        return self.margin - self.kernel.support - 1

    # -- the step ---------------------------------------------------------------
    def _stage_velocity(self, box, stage: int):
        """Solve for the velocity of the particles at their current displacement."""
        s = self.level.storage
        i0, j0, nx, ny = box
        timers = self.timers
        with timers("p2m"):
            work = self.solver.workspace(nx, ny)
            self._deposit_to_box(work, box)
        with timers("kernels"):         # once per new box shape, then from the cache
            self.solver.prepare(nx, ny)
        with timers("fft"):
            u, v = self.solver.velocity(work, nx, ny)
        with timers("m2p"):
            self.transfer.interpolate_box_to_level(self.level, s.stage_velocity[stage], u, v,
                                                   i0, j0, nx, ny, self._largest_displacement)
        return u, v

    def _tiled(self) -> bool:
        """Whether scatters run by tiles without atomics (on the CPU; the GPU's use
        atomic additions)."""
        return backend.ensure_initialized().arch == "cpu"

    def _deposit_to_box(self, work, box) -> None:
        """P2M of the particles (at their current displacement) onto the dense box."""
        self.transfer.deposit_level_to_box(self.level, work, *box,
                                           self._largest_displacement, self._tiled())

    def _displace(self, coefficients) -> float:
        largest = self._displace_level(self.level, coefficients, self._max_displacement())
        self._largest_displacement = largest
        return largest

    def _displace_level(self, level, coefficients, limit: float) -> float:
        """Set a level's displacements to sum_s c_s k_s; refuse moves beyond ``limit``."""
        s = level.storage
        c = np.zeros(4)
        c[:len(coefficients)] = coefficients
        with self.timers("push"):
            largest = displace(s.omega, s.displacement, *s.stage_velocity, c)
        if not largest <= limit:
            if not math.isfinite(largest):
                raise NumericalError(
                    f"non-finite particle displacement at step {self.step_count}, "
                    f"t = {self.time:.6g}: the velocity field has blown up.")
            raise NumericalError(
                f"particles would move {largest:.1f} spacings in one step (at most "
                f"{limit:.0f} allowed) at step {self.step_count}, "
                f"t = {self.time:.6g}; lower time.dt or time.lagrangian_cfl.")
        return largest

    def stable_dt(self) -> float:
        """The step the scene asks for now: fixed dt, or the Lagrangian CFL step."""
        fixed = self.scene.get("time.dt")
        if fixed is not None:
            return fixed
        return lagrangian_dt(self._velocity_gradient(), self.scene.get("time.lagrangian_cfl"))

    def _velocity_gradient(self) -> float:
        """||grad u||_inf of the current field, particles on their nodes."""
        box = self._box()
        self._displace([])
        u, v = self._stage_velocity(box, 0)
        return velocity_bounds(u, v, box[2], box[3], self.h, self.periodic)[0]

    def _margin_for(self, speed: float, dt: float, h: float | None = None,
                    granularity: int | None = None) -> int:
        """Box margin (nodes of spacing h) holding every stage position of a step of dt
        (and, for the split scheme, of its three sweeps): whole blocks, at least
        ``MARGIN_BLOCKS``, or a multiple of ``granularity`` nodes."""
        h = self.h if h is None else h
        travel = 1.5 * speed * dt / h if math.isfinite(speed) else 0.0
        needed = math.ceil(travel) + self.kernel.support + 2
        if self._split:     # the second x sweep reads velocity past the first's remesh
            needed += self.kernel.support
        if granularity is not None:
            return -(-needed // granularity) * granularity
        block = self.level.block
        return max(MARGIN_BLOCKS * block, -(-needed // block) * block)

    def _choose_dt(self, gradient: float, dt: float | None, until: float | None) -> float:
        """The step to take: ``dt``, the scene's fixed step or the Lagrangian CFL step,
        shortened so as not to pass ``until``; refused when not finite or unstable."""
        if dt is None:
            dt = self.scene.get("time.dt")
            if dt is None:
                dt = lagrangian_dt(gradient, self.scene.get("time.lagrangian_cfl"))
        if until is not None:
            remaining = until - self.time
            dt = remaining if dt >= remaining * (1 - 1e-12) else dt
        if dt == math.inf:
            raise NumericalError(
                f"the velocity is zero everywhere at step {self.step_count}, t = "
                f"{self.time:.6g}, so the Lagrangian CFL step is unbounded; set time.dt or "
                "run with an end time.")
        if not (dt >= 0 and math.isfinite(dt)):
            raise SceneError(f"the time step must be a finite number >= 0, not {dt!r}.")
        check_lagrangian_cfl(dt, gradient, self.step_count, self.time)
        return dt

    def step(self, dt: float | None = None, until: float | None = None) -> float:
        """Advance one step and return the dt taken.

        ``dt`` defaults to the scene's fixed step or the Lagrangian CFL step; with
        ``until`` the step is shortened so as not to pass that time.
        """
        started = wallclock.perf_counter()
        a, b = self.stepper.a, self.stepper.b
        timers = self.timers
        with timers("support"):
            box = self._box()
        # the remesh put the particles on their nodes, where the first stage's transfers
        # are copies that do not read the displacement
        self._largest_displacement = 0.0
        u, v = self._stage_velocity(box, 0)
        with timers("cfl"):
            gradient, speed = velocity_bounds(u, v, box[2], box[3], self.h, self.periodic)
        dt = self._choose_dt(gradient, dt, until)
        if not self.periodic:
            margin = self._margin_for(speed, dt)
            if margin > self.margin:
                self.margin = margin
                with timers("support"):
                    box = self._box()
                self._stage_velocity(box, 0)
        scale = dt / self.h
        if self._split:
            self._split_push_and_remesh(box, scale)
        else:
            for stage in range(1, self.stepper.stages):
                self._displace(scale * a[stage, :stage])
                self._stage_velocity(box, stage)
            self._displace(scale * b)
            with timers("remesh"):
                self._remesh(box)
        if self.diffusion is not None and dt > 0:
            with timers("diffusion"):
                self.diffusion.step(dt)
        with timers("support"):
            self._release()
            particles = self._particle_count()
        self.time += dt
        self.step_count += 1
        self._record_step(dt, particles, started)
        return dt

    def _record_step(self, dt: float, particles: int, started: float) -> None:
        """Book a finished step: its dt, its particles, its wall time since ``started``."""
        self.last_dt = dt
        self.peak_particles = max(self.peak_particles, particles)
        self.particle_steps += particles
        self.wall_time += wallclock.perf_counter() - started

    @property
    def _split(self) -> bool:
        """Whether the scene asks for the dimension-split push and remesh."""
        return self.scene.get("discretization.remesh_scheme") == "split"

    def _split_push_and_remesh(self, box, scale: float) -> None:
        """Dimension-split transport (Magni & Cottet 2012; Cottet et al. 2014): Strang
        sweeps along x over dt/2, y over dt, x over dt/2, each a 1D push along the axis
        followed by a 1D remesh onto the lattice, in a velocity frozen over the step.
        That velocity is the midpoint field u(t + dt/2), solved from the particles moved
        by half an Euler step (second order in time, like RK2, with two solves)."""
        self._displace([0.5 * scale])
        velocity = self._stage_velocity(box, 1)
        for axis, fraction in ((0, 0.5), (1, 1.0), (0, 0.5)):
            self._sweep(box, velocity[axis], axis, fraction * scale)

    def _sweep(self, box, component, axis: int, scale: float) -> None:
        """Push the particles along ``axis`` with the scene's Runge-Kutta scheme in the
        box velocity ``component`` (interpolated along the line) over scale = dt / h,
        then remesh them along that axis."""
        s = self.level.storage
        a, b = self.stepper.a, self.stepper.b
        for stage in range(self.stepper.stages):
            self._displace(scale * a[stage, :stage])
            with self.timers("m2p"):
                self.transfer.interpolate_box_to_level_along(
                    s.omega, s.displacement, s.stage_velocity[stage], component, *box, axis)
        self._displace(scale * b)
        with self.timers("remesh"):
            self._remesh(box, axis)

    def _remesh(self, box, axis: int | None = None) -> None:
        """Remesh the particles through a dense box on the step's ``box`` (along
        ``axis`` only for a sweep of the split scheme)."""
        self._remesh_through_box(self.level, self._largest_displacement, box,
                                 self._remesh_box.zeroed(box[2:]), axis)

    def _remesh_through_box(self, level, largest: float, box, work,
                            axis: int | None = None, bounds=None) -> None:
        """Remesh a level's particles, moved up to ``largest`` nodes, through a zeroed
        dense box ``work`` (kept between steps, :mod:`.lattice.boxes`) on the nodes
        ``box`` = (i0, j0, nx, ny), which hold every particle's stencil (tensor product;
        with ``axis``, the 1D kernel along that axis for particles displaced along it
        only): P2M onto the box, by tiles without atomics on the CPU
        (bit-reproducible), with atomics on the GPU or where a periodic lattice cannot
        be tiled; the box's blocks that hold vorticity then become the level's support
        and values. Half the time of a scatter into the sparse field, whose every
        write looks up (and activates) its block. ``bounds``: the level's active
        nodes, if known."""
        self.transfer.deposit_level_to_box(level, work, *box, largest, self._tiled(), axis,
                                           bounds)
        support.replace_from_box(level, work, *box[:2])

    def _release(self) -> None:
        if self.periodic:
            return
        self._book_released(support.release_quiet_blocks(
            self.level, self.scene.get("discretization.support_threshold")))

    def _book_released(self, released: dict) -> None:
        """Add what a release took to the run's ledger; NaN in it stops the run."""
        if not math.isfinite(released["circulation"]):
            raise NumericalError(
                f"the vorticity field holds NaN or Inf at step {self.step_count}, "
                f"t = {self.time:.6g}; the run was stopped.")
        for key, value in released.items():
            self.released[key] += value

    # -- running ------------------------------------------------------------------
    @property
    def end_time(self) -> float:
        return self.scene.get("time.end")

    def run(self, until: float | None = None, callbacks=()) -> "Simulation":
        """Step to ``until`` (default: the scene's end time), hitting it exactly."""
        until = self.end_time if until is None else float(until)
        check_every = self.scene.get("output.check_every")
        callbacks = list(callbacks)
        while self.time < until:
            self.step(until=until)
            if self.step_count % check_every == 0:
                self.check_finite()
            for callback in callbacks:
                if self.step_count % callback.every == 0:
                    callback.function(self)
        self.check_finite()
        return self

    def check_finite(self) -> None:
        """Raise NumericalError when the vorticity holds NaN or Inf."""
        m = self._moments()
        if not (math.isfinite(m["circulation"]) and math.isfinite(m["enstrophy"])):
            raise NumericalError(
                f"the vorticity field holds NaN or Inf at step {self.step_count}, "
                f"t = {self.time:.6g}; the run was stopped.")

    # -- evaluation ---------------------------------------------------------------
    def vorticity_at(self, points) -> np.ndarray:
        """Vorticity interpolated (with the remeshing kernel) at physical points (n, 2)."""
        points = np.asarray(points, dtype=float).reshape(-1, 2)
        if self.periodic:
            points = self._wrap(points)
        return interpolate_vorticity(self.level, points, self.kernel.name)

    def _wrap(self, points):
        origin = np.asarray(self.level.origin)
        size = np.asarray(self.level.shape) * self.h
        return origin + np.mod(points - origin, size)

    def velocity_at(self, points) -> np.ndarray:
        """Velocity (n, 2) at physical points from the lattice solve of the current field."""
        points = np.asarray(points, dtype=float).reshape(-1, 2)
        level = self.level
        if self.periodic:
            points = self._wrap(points)
        p = level.to_index_units(points)
        extra = None
        if not self.periodic and len(p):
            low = np.floor(p.min(axis=0)).astype(int) - self.kernel.support - 1
            high = np.ceil(p.max(axis=0)).astype(int) + self.kernel.support + 2
            extra = (low[0], low[1], high[0], high[1])
            bounds = support.active_node_bounds(level)
            if bounds is not None:
                span = max(high[0] - low[0], high[1] - low[1])
                if span > 4 * max(bounds[2] - bounds[0], bounds[3] - bounds[1], 256):
                    return self._direct_velocity(points)
        box = self._box(extra)
        self._displace([])
        i0, j0, nx, ny = box
        work = self.solver.workspace(nx, ny)
        self._deposit_to_box(work, box)
        u, v = self.solver.velocity(work, nx, ny)
        out = np.zeros((len(p), 2))
        self.transfer.interpolate_box_to_points(np.ascontiguousarray(p), out, u, v,
                                                i0, j0, nx, ny)
        return out

    def lattice_vorticity(self):
        """(x, y, omega): node coordinates and vorticity on the dense box of the support."""
        i0, j0, nx, ny = self._box()
        values = support.read_dense(self.level, i0, j0, nx, ny)
        x, y = self.level.node_positions(np.arange(i0, i0 + nx)[:, None],
                                         np.arange(j0, j0 + ny)[None, :])
        return np.broadcast_to(x, values.shape), np.broadcast_to(y, values.shape), values

    def export_grids(self) -> list:
        """The grids field exports write: (file-name suffix, level, vorticity on a box
        (i0, j0, nx, ny) of that level's nodes)."""
        return [("", self.level, lambda box: support.read_dense(self.level, *box))]

    def particles(self):
        """(positions (n, 2), circulations (n,)) of the particles with nonzero strength."""
        i0, j0, nx, ny = self._box()
        values = support.read_dense(self.level, i0, j0, nx, ny)
        ii, jj = np.nonzero(values)
        x, y = self.level.node_positions(ii + i0, jj + j0)
        return np.stack([x, y], axis=1), values[ii, jj] * self.h**2

    def _direct_velocity(self, points):
        positions, gamma = self.particles()
        return biot_savart(positions, gamma, points, core=self.h)

    def streamfunction_energy(self) -> float:
        """E = 1/2 int psi omega (the conserved kinetic energy of the unbounded flow)."""
        i0, j0, nx, ny = self._box()
        self._displace([])
        work = self.solver.workspace(nx, ny)
        self._deposit_to_box(work, (i0, j0, nx, ny))
        omega = work[:nx, :ny].copy()
        psi = self.solver.streamfunction(work, nx, ny)[:nx, :ny]
        return 0.5 * float((psi * omega).sum()) * self.h**2

    def _moments(self) -> dict:
        """Moments of the vorticity (see :func:`taichi_mr.diagnostics.level_moments`)."""
        return level_moments(self.level)

    def _particle_count(self) -> int:
        """Particles held: the nodes of the active blocks."""
        return support.active_block_count(self.level) * self.level.block**2

    def _extra_diagnostics(self) -> dict:
        """Diagnostics a kind of simulation adds to the common ones."""
        return {}

    def diagnostics(self) -> dict:
        """The diagnostics of DESIGN.md section 5 at the current time."""
        m = self._moments()
        out = {
            "time": self.time,
            "step": self.step_count,
            "dt": self.last_dt,
            "particles": self._particle_count(),
            "circulation": m["circulation"],
            "linear_impulse_x": m["linear_impulse_x"],
            "linear_impulse_y": m["linear_impulse_y"],
            "angular_impulse": m["angular_impulse"],
            "enstrophy": m["enstrophy"],
            "energy": self.streamfunction_energy(),
            "max_vorticity": m["max_vorticity"],
            "min_vorticity": m["min_vorticity"],
            "released_circulation": self.released["circulation"],
            "diffusion_substeps": self.diffusion.last_substeps if self.diffusion else 0,
        } | self._extra_diagnostics()
        if any(v.kind == "elliptical" for v in self.vortices):
            out["aspect_ratio"] = aspect_ratio(m["J20"], m["J11"], m["J02"])
            J = m["J20"] + m["J02"]
            J0 = self._initial["J20"] + self._initial["J02"]
            out["effective_viscosity"] = effective_viscosity(J, J0, m["circulation"], self.time)
        return out

    # -- lifetime -----------------------------------------------------------------
    def close(self) -> None:
        """Give the lattice storage back; the simulation is unusable afterwards."""
        if not getattr(self, "_closed", True):
            self.level.close()
            self._closed = True

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def __del__(self):
        try:
            self.close()
        except Exception:
            pass

    # -- checkpoints --------------------------------------------------------------
    def save_checkpoint(self, path):
        """Write the full state to an HDF5 checkpoint (atomically); returns its path."""
        from .io.checkpoint import save_checkpoint
        return save_checkpoint(self, path)

    @classmethod
    def from_checkpoint(cls, path) -> "Simulation":
        """A simulation in the state saved by :meth:`save_checkpoint` at ``path``."""
        from .io.checkpoint import load_checkpoint
        return load_checkpoint(path)


register_mode("uniform")(Simulation)


class SolverClock:
    """Mixin of the simulations whose solver keeps the clock: ``time`` and
    ``step_count`` are the solver's ``time`` and ``steps``."""

    @property
    def time(self) -> float:
        return self.solver.time

    @property
    def step_count(self) -> int:
        return self.solver.steps
