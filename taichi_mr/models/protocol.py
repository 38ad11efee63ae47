"""The model protocol: what the driver, the writers and the studies may ask of a model.

A model holds the numerics of one mode: its particles, operators and solvers. It is
built from a scene and the run's :class:`~taichi_mr.stepping.clock.Clock` (which it
reads, never advances) and takes no other part in running: the driver
(:class:`taichi_mr.simulation.Simulation`) chooses the time step, advances the clock,
runs the schedules and checkpoints. One step is

    rate = model.rate()          # the bound on ||grad u||_inf; the step begins here
    dt = (the driver's choice: the scene's fixed dt, or C / rate, at most max_step)
    model.advance(dt)            # the rest of the step

A new term of the vorticity equation (a body's forcing, a source) is an object every
model calls at the same point of :meth:`Model.advance`; a composite model (a
Cartesian model with body-fitted levels joined by a coupling) is a model whose
methods call its parts'.
"""

from __future__ import annotations

from typing import Callable, NamedTuple, Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class Model(Protocol):
    """One mode's numerics behind the driver (see the module docstring)."""

    #: Space dimension of the particles (exports and figures follow it).
    dimension: int
    #: The prognostic field, as messages name it ("vorticity field", "velocity").
    field_name: str
    #: The longest step the model allows (inf for most; the CFL step is capped by it).
    max_step: float
    #: What set the last rate: "walls" where a body's penalized velocity did, else
    #: the field's own gradient ("field").
    rate_source: str
    #: Accumulated wall time and calls per named stage of the step.
    timers: object

    def rate(self) -> float:
        """The rate that bounds the next step, dt <= C / rate (Lagrangian CFL, Eq. 22);
        may do the first stage of the step, which :meth:`advance` then continues."""

    def advance(self, dt: float) -> None:
        """Complete the step of length dt begun by :meth:`rate`."""

    def particle_count(self) -> int:
        """The particles the model holds now."""

    def is_finite(self) -> bool:
        """Whether every value of the field is finite."""

    def diagnostics(self, energy: bool = True) -> dict:
        """The mode's diagnostics now (the driver adds time, step and dt); with
        ``energy`` false, those that cost a velocity solve may be None."""

    def velocity_at(self, points) -> np.ndarray:
        """Velocity at physical points of the model's space."""

    def state(self) -> dict:
        """What persists between steps, as plain numbers, arrays and dicts of them."""

    def restore(self, state: dict) -> None:
        """Take a :meth:`state` of a model built from the same scene (SceneError, a
        clause completing "checkpoint ... ", when it does not fit)."""

    def close(self) -> None:
        """Give back what the model holds; it is unusable afterwards."""


class ExportGrid(NamedTuple):
    """A lattice the field exports write (``export_grids()`` lists them): a file-name
    ``suffix``; the ``grid`` (its ``shape``, ``block`` and ``periodic``, and
    ``node_positions(i, j)``, the physical nodes); ``bounds()``, the (i0, j0, i1, j1)
    of the nodes holding particles (None when none does); ``vorticity(box)``, the
    vorticity on the nodes of box (i0, j0, nx, ny)."""

    suffix: str
    grid: object
    bounds: Callable
    vorticity: Callable


#: The views a 2D vorticity model gives the writers besides the protocol.
VORTICITY_VIEWS = ("vorticity_at", "particles", "lattice_vorticity", "export_grids",
                   "support_box")
#: The views a 1D model gives the writers besides the protocol.
LINE_VIEWS = ("line_fields",)
