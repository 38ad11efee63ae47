"""What the models of the 2D vorticity equation share."""

from __future__ import annotations

import math

from ..diagnostics import elliptical_diagnostics, vorticity_diagnostics
from ..backend import default_threads
from ..kernels.remeshing import get_remesh_kernel
from ..lattice import support
from ..operators.diffusion import IsotropicPSE
from ..operators.heat_kernel import HeatKernelDiffusion
from ..scenes.initial import build_vortices
from ..stepping.stream import FreeStream
from ..timing import StageTimers


class VorticityModel:
    """The base of the 2D vorticity models: the run's clock, the stage timers, and the
    scene's viscosity, spacing ``h``, remeshing kernel, support threshold, initial
    vortices, free stream and outflow window; the diagnostics from the model's moments
    (the subclass gives ``moments()``, ``particle_count()`` and ``initial``, the moments
    at t = 0)."""

    dimension = 2
    field_name = "vorticity field"
    max_step = math.inf
    rate_source = "field"

    def __init__(self, scene, clock):
        self.clock = clock
        self.timers = StageTimers()
        self.viscosity = scene.get("flow.viscosity")
        self.h = scene.get("discretization.h")
        self.kernel = get_remesh_kernel(scene.get("discretization.remesh_kernel"))
        self.threshold = scene.get("discretization.support_threshold")
        self.vortices = build_vortices(scene.vortices)
        self.stream = FreeStream.of(scene)
        window = (scene.get("domain.window_x"), scene.get("domain.window_y"))
        self.window = window if any(window) else None

    def wall_bounded(self, gradient: float, walls: float) -> float:
        """The rate of a step whose field has velocity gradient ``gradient`` and whose
        bodies' penalized velocity has ``walls``: the larger (``rate_source`` says
        which)."""
        self.rate_source = "walls" if walls > gradient else "field"
        return max(gradient, walls)

    @property
    def free_stream(self):
        """The free stream (U, V) at the time last set by :meth:`stream_at`, or None."""
        return None if self.stream is None else self.stream.now

    def stream_at(self, time: float) -> None:
        """Set the free stream's time (nothing without one)."""
        if self.stream is not None:
            self.stream.set(time)

    def staged(self, solve, dt: float, fraction=None):
        """``solve(stage)`` with the free stream at the time of each Runge-Kutta stage
        of the step of ``dt`` from the clock's time (t + c_s dt), or at t + fraction dt
        for every stage."""
        start = self.clock.time

        def at_stage(stage=None):
            c = fraction if fraction is not None else self.scheme.c[stage]
            self.stream_at(start + c * dt)
            return solve() if stage is None else solve(stage)

        return at_stage

    def carry_released(self, dt: float) -> None:
        """Move the released vorticity (the ``released`` ledger) with the free stream
        over a step ``dt`` from the clock's time (its exact displacement)."""
        if self.stream is not None and dt > 0:
            support.carry_released(self.released,
                                   self.stream.travelled(self.clock.time,
                                                         self.clock.time + dt))

    def lattice_pse(self, scene) -> bool:
        """Whether the lattice levels diffuse by PSE (they keep its rates)."""
        return self.viscosity > 0 and scene.get("discretization.diffusion") == "pse"

    def lattice_diffusion(self, scene, level):
        """The diffusion of a lattice level that ``discretization.diffusion`` names: the
        heat kernel, or PSE with the scene's kernel, core and integrator (the model's
        ``scheme`` set); None for an inviscid scene."""
        if not self.viscosity > 0:
            return None
        if not self.lattice_pse(scene):
            return HeatKernelDiffusion(level, self.viscosity, self.threshold or 0.0,
                                       default_threads())
        return IsotropicPSE(level, self.viscosity, scene.get("discretization.pse_kernel"),
                            scene.get("discretization.pse_core_ratio"), self.scheme,
                            integrator=scene.get("discretization.pse_integrator"))

    def is_finite(self) -> bool:
        """Whether the circulation and enstrophy (so every value) are finite."""
        m = self.moments()
        return math.isfinite(m["circulation"]) and math.isfinite(m["enstrophy"])

    def _diagnostics(self, m: dict, energy: float, released: float, substeps: int,
                     extra=None) -> dict:
        """The vorticity diagnostics from the moments ``m``, then ``extra``, then the
        elliptical vortex's where the scene has one."""
        out = vorticity_diagnostics(self.particle_count(), m,
                                    energy, released, substeps) | (extra or {})
        if any(v.kind == "elliptical" for v in self.vortices):
            out |= elliptical_diagnostics(m, self.initial, self.clock.time)
        return out
