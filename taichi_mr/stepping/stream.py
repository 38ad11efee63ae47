"""The free stream: a uniform velocity added to the vortices', started impulsively at
t = 0 or ramped linearly from rest (``flow.free_stream``, ``flow.free_stream_ramp``).

A model sets the stream's time (:meth:`FreeStream.set`) before each velocity it
evaluates: the Runge-Kutta stage's time t + c_s dt, the split scheme's midpoint, the
clock's time for the first stage and for ``velocity_at``; ``now`` is then the stream
there. The displacement it gives over a step, what carries the released vorticity, is
its exact integral (:meth:`FreeStream.travelled`).
"""

from __future__ import annotations

from ..bodies.geometry import Motion


class FreeStream:
    """The stream ``velocity`` (U, V), ramped from rest over ``ramp`` (None: an
    impulsive start)."""

    def __init__(self, velocity, ramp: float | None = None):
        self.motion = Motion(tuple(velocity), 0.0, "impulsive" if ramp is None else "ramp",
                             1.0 if ramp is None else ramp)
        self.now = self.motion.velocity

    @classmethod
    def of(cls, scene):
        """The scene's free stream, or None without one."""
        stream = scene.get("flow.free_stream")
        return None if stream is None else cls(stream, scene.get("flow.free_stream_ramp"))

    def at(self, time: float) -> tuple:
        """(U, V) at ``time``."""
        u, v = self.motion.velocity
        g = self.motion.factor(time)
        return (u * g, v * g)

    def set(self, time: float) -> tuple:
        """Make ``now`` the stream at ``time``, and return it."""
        self.now = self.at(time)
        return self.now

    def travelled(self, start: float, end: float) -> tuple:
        """The displacement the stream gives from ``start`` to ``end``."""
        u, v = self.motion.velocity
        d = self.motion.travelled(end) - self.motion.travelled(start)
        return (u * d, v * d)
