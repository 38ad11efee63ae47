"""The folder of a run: what a run writes, and when.

``scene.toml`` (the resolved scene, so that ``taichi-mr run <folder>/scene.toml``
repeats the run), ``diagnostics.csv`` (a row every ``output.diagnostics_every`` steps
and at the end), ``summary.json`` (written at the end), field exports every
``output.fields_every`` of simulated time (0: at the start and the end only), particle
snapshots with them when ``output.particles`` is true, and ``checkpoint.h5`` every
``output.checkpoint_every`` (0: at the end only). Outputs are due at the first step at
or past their scheduled time, so writing them never changes the steps a run takes.
See ``docs/outputs.md``.

A run resumed in its own folder appends to it: diagnostics rows after the
checkpoint's step are dropped first, so the file reads as one run.
"""

from __future__ import annotations

import csv
import importlib.util
import json
import math
import time as wallclock
from pathlib import Path

import tomli_w

from .. import backend
from ..errors import SceneError, TaichiMRError
from ..simulation import Callback
from ..versions import versions
from .checkpoint import save_checkpoint
from .export import FieldSeries, ParticleSeries
from .figures import save_vorticity_png

SCENE = "scene.toml"
DIAGNOSTICS = "diagnostics.csv"
SUMMARY = "summary.json"
CHECKPOINT = "checkpoint.h5"


class Schedule:
    """Simulated times k * every (k = 1, 2, ...): due at the first step at or past one."""

    def __init__(self, every: float, now: float):
        self.every = every
        self.next = self._after(now) if every > 0 else math.inf

    def _after(self, t: float) -> float:
        return (math.floor(t / self.every * (1 + 1e-12)) + 1) * self.every

    def due(self, t: float) -> bool:
        if t < self.next * (1 - 1e-12):
            return False
        self.next = self._after(t)
        return True


class RunFolder:
    """Writes the outputs of ``sim`` into ``path`` on the scene's schedules.

    ``resume=True`` continues a run in the folder that holds it (see the module
    docstring); otherwise the folder must not hold a run yet.
    """

    def __init__(self, path, sim, resume: bool = False):
        self.path = Path(path)
        self.sim = sim
        self.started = wallclock.perf_counter()
        out = sim.scene.get
        if not resume and (self.path / SCENE).exists():
            raise SceneError(f"the folder {str(self.path)!r} already holds a run; choose "
                             "another --out.")
        self.path.mkdir(parents=True, exist_ok=True)
        continuing = resume and (self.path / DIAGNOSTICS).exists()
        self.fields = FieldSeries(self.path)
        self.particles = ParticleSeries(self.path, sim.time if continuing else None) \
            if out("output.particles") else None
        self.field_times = Schedule(out("output.fields_every"), sim.time)
        self.checkpoint_times = Schedule(out("output.checkpoint_every"), sim.time)
        self._last_row = self._last_fields = self._last_checkpoint = None
        if not (self.path / SCENE).exists():
            (self.path / SCENE).write_text(tomli_w.dumps(sim.scene.data))
        rows = self._kept_rows() if continuing else []
        self._columns = list(rows[0]) if rows else list(sim.diagnostics())
        self._csv_file = open(self.path / DIAGNOSTICS, "w", newline="")
        self._csv = csv.DictWriter(self._csv_file, self._columns, extrasaction="ignore")
        self._csv.writeheader()
        self._csv.writerows(rows)
        if not continuing:
            self.write_row(sim)
            self.write_fields(sim)

    def _kept_rows(self) -> list:
        with open(self.path / DIAGNOSTICS, newline="") as f:
            return [row for row in csv.DictReader(f) if int(row["step"]) <= self.sim.step_count]

    # -- outputs ------------------------------------------------------------------
    def write_row(self, sim) -> None:
        """Append the current diagnostics to diagnostics.csv."""
        self._csv.writerow(sim.diagnostics())
        self._csv_file.flush()
        self._last_row = sim.step_count

    def write_fields(self, sim) -> None:
        """Export the fields (and the particles, when asked for) now."""
        self.fields.write(sim)
        if self.particles is not None:
            self.particles.write(sim)
        self._last_fields = sim.step_count

    def write_checkpoint(self, sim) -> Path:
        """Replace checkpoint.h5 by the current state."""
        self._last_checkpoint = sim.step_count
        return save_checkpoint(sim, self.path / CHECKPOINT)

    def _on_step(self, sim) -> None:
        if self.field_times.due(sim.time):
            self.write_fields(sim)
        if self.checkpoint_times.due(sim.time):
            self.write_checkpoint(sim)

    def callbacks(self) -> list:
        """Callbacks for :meth:`Simulation.run` that write the outputs on schedule."""
        return [Callback(self.write_row, self.sim.scene.get("output.diagnostics_every")),
                Callback(self._on_step, 1)]

    # -- the end ------------------------------------------------------------------
    def finish(self, error: Exception | None = None) -> dict:
        """Final outputs (unless the run failed) and summary.json; returns the summary."""
        sim = self.sim
        if error is None:
            if self._last_row != sim.step_count:
                self.write_row(sim)
            if self._last_fields != sim.step_count:
                self.write_fields(sim)
            if self._last_checkpoint != sim.step_count:
                self.write_checkpoint(sim)
            if importlib.util.find_spec("matplotlib") is not None:
                save_vorticity_png(sim, self.path / "vorticity.png")
        self.close()
        summary = self.summary(error)
        (self.path / SUMMARY).write_text(json.dumps(summary, indent=2, allow_nan=False) + "\n")
        return summary

    def summary(self, error: Exception | None = None) -> dict:
        """The content of summary.json."""
        sim = self.sim
        settings = backend.settings()
        try:
            final = _json_safe(sim.diagnostics())
        except TaichiMRError:      # the state that stopped the run may have none
            final = None
        return {
            "scene": sim.scene.name,
            "status": _status(error),
            "time": sim.time,
            "steps": sim.step_count,
            "wall_time": sim.wall_time,
            "elapsed": wallclock.perf_counter() - self.started,
            "particle_steps": sim.particle_steps,
            "particle_steps_per_second": sim.particle_steps / sim.wall_time
            if sim.wall_time > 0 else None,
            "peak_particles": sim.peak_particles,
            "final": final,
            "backend": {"arch": settings.arch, "precision": settings.precision,
                        "threads": settings.threads},
            "versions": versions(),
        }

    def close(self) -> None:
        """Close the open files (the run folder stays valid up to the last output)."""
        self.fields.close()
        self._csv_file.close()


def _status(error) -> str:
    if error is None:
        return "finished"
    if isinstance(error, KeyboardInterrupt):
        return "interrupted"
    return f"failed: {error}"


def _json_safe(values: dict) -> dict:
    """Plain floats and ints, with NaN and infinities as null."""
    out = {}
    for key, value in values.items():
        value = value.item() if hasattr(value, "item") else value
        out[key] = None if isinstance(value, float) and not math.isfinite(value) else value
    return out
