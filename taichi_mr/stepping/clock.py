"""The clock of a run: its time and the number of steps taken.

The driver (:class:`taichi_mr.simulation.Simulation`) owns it and advances it after
every step; the models read it, to name where a run stopped in their messages and to
schedule work of their own (an adaptation every n steps).
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class Clock:
    """Time and steps taken of one run."""

    time: float = 0.0
    step: int = 0

    def where(self) -> str:
        """'step n, t = ...', the place of a message in the run."""
        return f"step {self.step}, t = {self.time:.6g}"
