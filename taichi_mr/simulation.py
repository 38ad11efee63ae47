"""The simulation: the one driver of every mode.

``Simulation(scene)`` builds the scene's model (:mod:`taichi_mr.models`: one per
``flow.equation`` and ``multiresolution.mode``) and runs it: the clock, the choice of
the time step, the run loop with its callbacks on schedules (diagnostics, field
exports, checkpoints, progress), the cost counters and the finite-value check. The
numerics of a step are the model's (:class:`~taichi_mr.models.protocol.Model`); the
driver does the same for every model:

    rate = model.rate()                    # the step begins
    dt = fixed dt, or C / rate (<= model.max_step), not past the end time
    model.advance(dt)                      # the step ends
    clock and counters advance

A checkpoint holds the scene and :meth:`Simulation.state`; loading one builds the
simulation from the stored scene and restores the state into it.
"""

from __future__ import annotations

import math
import time as wallclock
from pathlib import Path
from dataclasses import dataclass
from typing import Callable

from . import backend
from .errors import NumericalError, SceneError
from .io.checkpoint import checkpoint_errors, read_checkpoint, write_checkpoint
from .models import build_model
from .parallel.world import world
from .scenes.schema import Scene
from .stepping.clock import Clock
from .stepping.timestep import check_lagrangian_cfl, scene_dt, scene_step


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


class Simulation:
    """A run of one scene: its model (``sim.model``) stepped by the one driver."""

    def __init__(self, scene):
        self.scene = as_scene(scene)
        backend.init(self.scene.get("backend.arch"), self.scene.get("backend.precision"))
        self.clock = Clock()
        self.model = None           # close() and __del__ see no model if the build fails
        self.model = build_model(self.scene, self.clock)
        self.last_dt = 0.0
        self.last_dt_limit = ""         # the bound that set the last step (diagnostics)
        self.wall_time = 0.0
        self.particle_steps = 0
        self.peak_particles = 0

    # -- the clock ----------------------------------------------------------------------
    @property
    def time(self) -> float:
        """The scene's time t."""
        return self.clock.time

    @property
    def step_count(self) -> int:
        """Steps taken."""
        return self.clock.step

    @property
    def end_time(self) -> float:
        """The scene's end time."""
        return self.scene.get("time.end")

    @property
    def dimension(self) -> int:
        """Space dimension of the model's particles."""
        return self.model.dimension

    @property
    def timers(self):
        """Wall time and calls per stage of the model's steps."""
        return self.model.timers

    # -- stepping -----------------------------------------------------------------------
    def stable_dt(self) -> float:
        """The step the scene asks for now: fixed dt, or the Lagrangian CFL step."""
        return scene_dt(self.scene, self.model.rate(), self.model.max_step)

    def _choose_dt(self, rate: float, dt: float | None, until: float | None) -> tuple:
        """(dt, its limit) of the step to take: ``dt`` ("given"), the scene's fixed step
        or the Lagrangian CFL step (at most the model's longest; see
        :func:`~taichi_mr.stepping.timestep.scene_step`), shortened so as not to pass
        ``until`` ("end"); refused when not finite or unstable. A Lagrangian CFL step
        that the bodies' walls bound is "lagrangian_cfl_walls"."""
        limit = "given"
        if dt is None:
            dt, limit = scene_step(self.scene, rate, self.model.max_step)
            if limit == "lagrangian_cfl" and self.model.rate_source == "walls":
                limit = "lagrangian_cfl_walls"
        if until is not None:
            remaining = until - self.time
            if dt >= remaining * (1 - 1e-12):
                dt, limit = remaining, "end"
        if dt == math.inf:
            raise NumericalError(
                f"the velocity is zero everywhere at {self.clock.where()}, so the "
                "Lagrangian CFL step is unbounded; set time.dt or run with an end time.")
        if not (dt >= 0 and math.isfinite(dt)):
            raise SceneError(f"the time step must be a finite number >= 0, not {dt!r}.")
        check_lagrangian_cfl(dt, rate, self.step_count, self.time)
        return dt, limit

    def step(self, dt: float | None = None, until: float | None = None) -> float:
        """Advance one step and return the dt taken.

        ``dt`` defaults to the scene's fixed step or the Lagrangian CFL step; with
        ``until`` the step is shortened so as not to pass that time.
        """
        started = wallclock.perf_counter()
        dt, limit = self._choose_dt(self.model.rate(), dt, until)
        self.model.advance(dt)
        particles = self.model.particle_count()
        ends = until is not None and dt == until - self.clock.time
        self.clock.time = until if ends else self.clock.time + dt
        self.clock.step += 1
        self.last_dt, self.last_dt_limit = dt, limit
        self.peak_particles = max(self.peak_particles, particles)
        self.particle_steps += particles
        self.wall_time += wallclock.perf_counter() - started
        return dt

    def run(self, until: float | None = None, callbacks=()) -> "Simulation":
        """Step to ``until`` (default: the scene's end time), hitting it exactly, with
        the finite-value check every ``output.check_every`` steps and each callback
        after every ``callback.every``-th step."""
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
        """Raise NumericalError when the model's field holds NaN or Inf."""
        if not self.model.is_finite():
            raise NumericalError(f"the {self.model.field_name} holds NaN or Inf at "
                                 f"{self.clock.where()}; the run was stopped.")

    # -- evaluation ---------------------------------------------------------------------
    def diagnostics(self, energy: bool = True) -> dict:
        """Time, step and dt, then the model's diagnostics (docs/outputs.md); with
        ``energy`` false, those that cost a velocity solve are None."""
        return {"time": self.time, "step": self.step_count, "dt": self.last_dt,
                "dt_limit": self.last_dt_limit} \
            | self.model.diagnostics(energy)

    def vorticity_at(self, points):
        """Vorticity at physical points (n, 2)."""
        return self.model.vorticity_at(points)

    def velocity_at(self, points):
        """Velocity at physical points (n, 2) (u (n,) at points x (n,) in 1D)."""
        return self.model.velocity_at(points)

    # -- state and checkpoints --------------------------------------------------------------
    def state(self) -> dict:
        """The run's state: clock, cost counters and the model's state."""
        return {"clock": {"time": self.clock.time, "step": self.clock.step},
                "counters": {"last_dt": self.last_dt, "last_dt_limit": self.last_dt_limit,
                             "wall_time": self.wall_time,
                             "particle_steps": self.particle_steps,
                             "peak_particles": self.peak_particles},
                "model": self.model.state()}

    def restore(self, state: dict) -> None:
        """Take a :meth:`state` of a simulation of the same scene."""
        self.model.restore(state["model"])
        counters = state["counters"]
        self.last_dt = float(counters["last_dt"])
        self.last_dt_limit = str(counters.get("last_dt_limit", ""))
        self.wall_time = float(counters["wall_time"])
        self.particle_steps = int(counters["particle_steps"])
        self.peak_particles = int(counters["peak_particles"])
        self.clock.time = float(state["clock"]["time"])
        self.clock.step = int(state["clock"]["step"])

    def save_checkpoint(self, path):
        """Write the scene and the state to an HDF5 checkpoint (atomically); returns its
        path. On many ranks every rank gathers the state and rank 0 writes it."""
        state = self.state()
        if not world().root:
            return Path(path)
        return write_checkpoint(path, self.scene, state)

    @classmethod
    def from_checkpoint(cls, path) -> "Simulation":
        """A simulation in the state saved by :meth:`save_checkpoint` at ``path``."""
        scene, state = read_checkpoint(path)
        sim = cls(scene)
        try:
            with checkpoint_errors(path):
                sim.restore(state)
        except BaseException:
            sim.close()
            raise
        return sim

    # -- lifetime -----------------------------------------------------------------------
    def close(self) -> None:
        """Give the model's storage back; the simulation is unusable afterwards."""
        if self.model is not None:
            self.model.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def __del__(self):
        try:
            self.close()
        except Exception:
            pass
