"""The folder of a run: what a run writes, and when.

``scene.toml`` (the resolved scene, the keys it reads, so that ``taichi-mr run
<folder>/scene.toml`` repeats the run), ``diagnostics.csv`` (a row every
``output.diagnostics_every`` steps and at the end, the energy in those of multiples of
``output.energy_every`` steps and the last), ``summary.json`` (written at the end), field exports every
``output.fields_every`` of simulated time (0: at the start and the end only), particle
snapshots with them when ``output.particles`` is true, and ``checkpoint.h5`` every
``output.checkpoint_every`` (0: at the end only). Outputs are due at the first step at
or past their scheduled time, so writing them never changes the steps a run takes.
See ``docs/outputs.md``.

A run resumed in its own folder appends to it: diagnostics rows after the
checkpoint's step are dropped first, so the file reads as one run.

Faults: no file of the folder is ever half-written. ``scene.toml``, ``summary.json``
and ``checkpoint.h5`` are written under a temporary name and renamed over the old
file; a diagnostics row is appended with one write (undone if the write fails). No
checkpoint of a state holding NaN or Inf is written. A failed write raises
:class:`~taichi_mr.io.files.OutputError`. A run stopped by :class:`Interrupted`
(the command's SIGINT / SIGTERM handler) writes a checkpoint of its last completed
step before the summary.
"""

from __future__ import annotations

import csv
import importlib.util
import io
import json
import math
import os
import signal
import time as wallclock
from pathlib import Path

import tomli_w

from .. import backend
from ..errors import SceneError, TaichiMRError
from ..parallel.world import world
from ..simulation import Callback
from ..versions import versions
from .diagnostics_file import read_diagnostics
from .export import ParticleSeries, field_series
from .figures import save_final_figures
from .files import OutputError, atomic_write_text, write_failure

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


class Interrupted(KeyboardInterrupt):
    """A run asked to stop by a signal (the command's SIGINT / SIGTERM handler).

    ``graceful``: raised between two steps, so the state is a good one and
    :meth:`RunFolder.finish` writes a checkpoint of it; False for a second signal,
    raised wherever Python was (no checkpoint). :meth:`RunFolder.finish` fills in
    ``step``, ``time`` and ``checkpoint`` (the path written, or None).
    """

    def __init__(self, signum: int, graceful: bool = True):
        super().__init__(signal.Signals(signum).name)
        self.signum = signum
        self.graceful = graceful
        self.step = self.time = self.checkpoint = None

    @property
    def name(self) -> str:
        return signal.Signals(self.signum).name

    @property
    def exit_code(self) -> int:
        """128 + the signal number, as a shell reports a process killed by it."""
        return 128 + self.signum

    def describe(self) -> str:
        """One line: where the run stopped and how to continue it."""
        if self.step is None:
            return f"interrupted by {self.name} before the run started."
        where = f"interrupted by {self.name} at step {self.step}, t = {self.time:.6g}"
        if self.checkpoint is None:
            return f"{where}; no checkpoint of this state was written."
        return (f"{where}; checkpoint written to {str(self.checkpoint)!r} "
                f"(continue with 'taichi-mr resume {self.checkpoint}').")


class _Rows:
    """``diagnostics.csv``: the header and ``rows`` written atomically, then one row
    per call of :meth:`write`, appended with one unbuffered write (on disk at once;
    cut back if the write fails, so the file never ends in half a row)."""

    def __init__(self, path: Path, columns: list, rows=()):
        self.path = path
        self.columns = columns
        self._fd = None
        if world().root:
            atomic_write_text(path, self._render(dict(zip(columns, columns)), *rows))
            self._fd = os.open(path, os.O_WRONLY | os.O_APPEND)

    def _render(self, *rows) -> str:
        text = io.StringIO()
        writer = csv.DictWriter(text, self.columns, extrasaction="ignore")
        writer.writerows(rows)
        return text.getvalue()

    def write(self, row: dict) -> None:
        if self._fd is None:        # not rank 0
            return
        data = memoryview(self._render(row).encode("utf-8"))
        size = None
        try:
            size = os.fstat(self._fd).st_size
            while data:
                data = data[os.write(self._fd, data):]
        except OSError as err:
            if size is not None:
                try:
                    os.ftruncate(self._fd, size)
                except OSError:
                    pass
            raise write_failure(self.path, err) from None

    def close(self) -> None:
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None


class RunFolder:
    """Writes the outputs of ``sim`` into ``path`` on the scene's schedules.

    ``resume=True`` continues a run in the folder that holds it (see the module
    docstring); otherwise the folder must not hold a run yet.
    """

    def __init__(self, path, sim, resume: bool = False):
        self.path = Path(path)
        self.sim = sim
        self.started = wallclock.perf_counter()
        self._first_step = sim.step_count
        out = sim.scene.get
        ranks = world()        # on many ranks, rank 0's folder decides
        if not resume and ranks.max(float((self.path / SCENE).exists())):
            raise SceneError(f"the folder {str(self.path)!r} already holds a run; choose "
                             "another --out.")
        if ranks.root:           # the other ranks compute every output, and write none
            self.path.mkdir(parents=True, exist_ok=True)
        continuing = resume and bool(ranks.max(float((self.path / DIAGNOSTICS).exists())))
        self.fields = field_series(self.path, sim, sim.time if continuing else None)
        self.particles = ParticleSeries(self.path, sim.time if continuing else None) \
            if out("output.particles") else None
        self.field_times = Schedule(out("output.fields_every"), sim.time)
        self.checkpoint_times = Schedule(out("output.checkpoint_every"), sim.time)
        self._last_row = self._last_fields = self._last_checkpoint = None
        if ranks.root and not (self.path / SCENE).exists():
            atomic_write_text(self.path / SCENE, tomli_w.dumps(sim.scene.data))
        rows = self._kept_rows() if continuing and ranks.root else []
        columns = list(sim.diagnostics(energy=False))      # on every rank
        self._columns = list(rows[0]) if rows else columns
        self._rows = _Rows(self.path / DIAGNOSTICS, self._columns, rows)
        if not continuing:
            self.write_row(sim)
            self.write_fields(sim)

    def _kept_rows(self) -> list:
        with open(self.path / DIAGNOSTICS, newline="") as f:
            return [row for row in csv.DictReader(f) if int(row["step"]) <= self.sim.step_count]

    # -- outputs ------------------------------------------------------------------
    def write_row(self, sim, energy: bool | None = None) -> None:
        """Append the current diagnostics to diagnostics.csv (on disk at once); the
        energy where ``energy``, by default at multiples of ``output.energy_every`` and
        at the end time."""
        if energy is None:
            every = sim.scene.get("output.energy_every") or 1
            energy = sim.step_count % every == 0 or sim.time >= sim.end_time
        self._rows.write(sim.diagnostics(energy))
        self._last_row = sim.step_count

    def write_fields(self, sim) -> None:
        """Export the fields (and the particles, when asked for) now."""
        try:
            for series in self.fields:
                series.write(sim)
            if self.particles is not None:
                self.particles.write(sim)
        except OutputError:
            raise
        except OSError as err:
            raise write_failure(self.path, err, "the field exports in") from None
        self._last_fields = sim.step_count

    def write_checkpoint(self, sim) -> Path:
        """Replace checkpoint.h5 by the current state; a state holding NaN or Inf
        raises NumericalError instead (the previous checkpoint stays)."""
        sim.check_finite()
        path = sim.save_checkpoint(self.path / CHECKPOINT)
        self._last_checkpoint = sim.step_count
        return path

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
    def finish(self, error: BaseException | None = None) -> dict:
        """Final outputs and summary.json; returns the summary.

        ``error``: what stopped the run (None: it reached its end). A run that failed
        gets no final outputs; a graceful :class:`Interrupted` gets a diagnostics
        row and a checkpoint of the current state. When those final outputs fail
        (a full disk, a state holding NaN), the summary records that failure and it
        is raised after summary.json is written. A summary.json that cannot be
        written raises only when nothing else stopped the run.
        """
        failure = None
        try:
            if error is None:
                self._final_outputs()
            elif isinstance(error, Interrupted) and error.graceful:
                self._stop_outputs(error)
        except (TaichiMRError, KeyboardInterrupt) as err:
            failure = err
        for stop in (error, failure):
            if isinstance(stop, Interrupted):
                stop.step, stop.time = self.sim.step_count, self.sim.time
        try:
            self.close()
        except OSError as err:
            failure = failure or write_failure(self.path, err)
        summary = self.summary(failure or error)
        try:
            if world().root:
                atomic_write_text(self.path / SUMMARY,
                                  json.dumps(summary, indent=2, allow_nan=False) + "\n")
        except OutputError:
            if failure is None and error is None:
                raise
            # else the run stopped for another reason, which the caller reports
        if failure is not None:
            raise failure
        return summary

    def _final_outputs(self) -> None:
        sim = self.sim
        if self._last_row != sim.step_count:
            self.write_row(sim, energy=True)
        if self._last_fields != sim.step_count:
            self.write_fields(sim)
        if self._last_checkpoint != sim.step_count:
            self.write_checkpoint(sim)
        if importlib.util.find_spec("matplotlib") is not None:
            save_final_figures(sim, self.path)

    def _stop_outputs(self, stop: Interrupted) -> None:
        sim = self.sim
        if self._last_row != sim.step_count:
            self.write_row(sim, energy=True)
        if self._last_checkpoint != sim.step_count:
            self.write_checkpoint(sim)
        stop.checkpoint = self.path / CHECKPOINT

    def summary(self, error: Exception | None = None) -> dict:
        """The content of summary.json."""
        sim = self.sim
        settings = backend.settings()
        try:
            final = _json_safe(sim.diagnostics())
        except TaichiMRError:      # the state that stopped the run may have none
            final = None
        summary = {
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
            "diffusion": (sim.scene.get("discretization.diffusion") or "pse")
            if sim.scene.get("flow.viscosity") else None,
            "final": final,
            "backend": {"arch": settings.arch, "precision": settings.precision,
                        "threads": settings.threads},
            "ranks": ranks_summary(sim.step_count - self._first_step),
            "versions": versions(),
        }
        bodies = getattr(sim.model, "bodies", None)
        ranks = world()             # rank 0 reads the file, every rank takes part
        written = ranks.root and (self.path / DIAGNOSTICS).exists()
        if bodies is not None and ranks.share(written):
            history = ranks.share(read_diagnostics(self.path / DIAGNOSTICS) if written
                                  else None)
            summary["shedding"] = bodies.shedding(history)
            summary["wake"] = _json_safe_nested(bodies.wake(
                history, sim.velocity_at, sim.scene.get("flow.free_stream")))
        return summary

    def close(self) -> None:
        """Close the open files (the run folder stays valid up to the last output)."""
        try:
            for series in self.fields:
                series.close()
        finally:
            self._rows.close()


def ranks_summary(steps: int) -> dict:
    """The MPI ranks and the bytes they sent each other (all ranks together, since
    the process started), in all and per step of the ``steps`` it took, by kind
    (docs/parallel.md)."""
    ranks = world()
    sent = {kind: int(ranks.sum(float(n))) for kind, n in ranks.sent.items()}
    steps = max(steps, 1)
    return {"ranks": ranks.size, "sent_bytes": sent,
            "sent_bytes_per_step": {kind: n / steps for kind, n in sent.items()}}


def _status(error) -> str:
    if error is None:
        return "finished"
    if isinstance(error, KeyboardInterrupt):
        return "interrupted"
    return f"failed: {error}"


def _json_safe_nested(values: dict) -> dict:
    """:func:`_json_safe` of each dict among the values (None left as it is)."""
    return {key: None if value is None else _json_safe(value)
            for key, value in values.items()}


def _json_safe(values: dict) -> dict:
    """Plain floats and ints, with NaN and infinities as null."""
    out = {}
    for key, value in values.items():
        value = value.item() if hasattr(value, "item") else value
        out[key] = None if isinstance(value, float) and not math.isfinite(value) else value
    return out
