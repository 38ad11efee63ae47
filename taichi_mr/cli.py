"""The ``taichi-mr`` command: scenes, runs, restarts, versions and studies.

Every error a user can cause (a bad scene, a bad argument, a numerical stop, an
output that cannot be written) ends the command with one line
``taichi-mr: error: <reason>`` on stderr and exit code 2. ``run`` and ``resume``
stop on SIGINT (Ctrl-C) or SIGTERM after the step in progress: they write a
checkpoint of that state and summary.json, print one line, and exit with 130 or 143
(128 + the signal number); a second signal stops at once, without a checkpoint.
See the Faults section of ``docs/outputs.md``.
"""

from __future__ import annotations

import argparse
import re
import signal
import sys
import time as wallclock
from datetime import datetime
from pathlib import Path

import numpy as np
from tqdm import tqdm

from . import backend
from .errors import NumericalError, SceneError, TaichiMRError
from .io.checkpoint import read_checkpoint
from .io.run_folder import Interrupted, RunFolder
from .parallel.world import launched_ranks, mpi_available, world
from .scenes.loader import list_scenes, load_scene, parse_override
from .simulation import Callback, Simulation
from .versions import versions

PROG = "taichi-mr"


class UsageError(TaichiMRError):
    """The command line itself is wrong (unknown option, missing argument)."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        raise UsageError(f"{message} (see '{self.prog} --help').")


def _parser() -> argparse.ArgumentParser:
    parser = _Parser(prog=PROG, description="Remeshed vortex particle simulations.")
    commands = parser.add_subparsers(dest="command", required=True, metavar="command")

    commands.add_parser("scenes", help="list the built-in scenes").set_defaults(main=_scenes)

    run = commands.add_parser("run", help="run a scene into a run folder")
    run.add_argument("scene", help="a built-in scene name or a TOML file")
    run.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                     help="override a scene key (dotted, e.g. discretization.h=0.05)")
    run.add_argument("--out", help="run folder (default: runs/<scene>-<timestamp>)")
    run.add_argument("--arch", choices=backend.ARCHS, help="override backend.arch")
    run.add_argument("--quiet", action="store_true", help="no progress bar or summary line")
    run.add_argument("--threads", type=_positive, help=THREADS_HELP)
    run.set_defaults(main=_run)

    resume = commands.add_parser("resume", help="continue a run from its checkpoint")
    resume.add_argument("checkpoint", help="a checkpoint.h5 written by a run")
    resume.add_argument("--until", type=float, help="final time (default: the scene's time.end)")
    resume.add_argument("--out", help="run folder (default: the checkpoint's folder)")
    resume.add_argument("--quiet", action="store_true", help="no progress bar or summary line")
    resume.add_argument("--threads", type=_positive, help=THREADS_HELP)
    resume.set_defaults(main=_resume)

    commands.add_parser("info", help="versions, architecture and threads").set_defaults(
        main=_info)

    commands.add_parser("studies", help="list the built-in studies").set_defaults(
        main=_studies)

    study = commands.add_parser("study", help="run a convergence / work-precision study")
    study.add_argument("name", help="a built-in study (see 'taichi-mr studies')")
    study.add_argument("--quick", action="store_true", help="three coarse resolutions")
    study.add_argument("--out", help="output folder (default: studies/<name>)")
    study.add_argument("--quiet", action="store_true", help="no line per run")
    study.set_defaults(main=_study)
    return parser


THREADS_HELP = ("CPU threads of this process (default: its cores, shared between the MPI "
                "ranks on one machine)")


def _positive(text: str) -> int:
    if not text.isdigit() or int(text) < 1:
        raise argparse.ArgumentTypeError(f"expected a positive whole number, not {text!r}")
    return int(text)


def _threads(scene, threads: int | None) -> None:
    """Initialise the backend with ``threads`` (the scene's arch and precision)."""
    if threads is not None:
        backend.init(scene.get("backend.arch"), scene.get("backend.precision"), threads)


# -- commands -------------------------------------------------------------------
def _scenes(args) -> int:
    scenes = list_scenes()
    width = max(len(name) for name, _ in scenes)
    for name, description in scenes:
        print(f"{name:<{width}}  {description}")
    return 0


def _run(args) -> int:
    with StopSignals() as stop:
        overrides = dict(parse_override(text) for text in args.set)
        if args.arch:
            overrides["backend.arch"] = args.arch
        scene = load_scene(args.scene, overrides)
        _threads(scene, args.threads)
        out = Path(args.out) if args.out else default_folder(scene.name)
        with Simulation(scene) as sim:
            stop.check()
            return _drive(RunFolder(out, sim), sim.end_time, args.quiet, stop)


def _resume(args) -> int:
    with StopSignals() as stop:
        if args.threads is not None:
            _threads(read_checkpoint(args.checkpoint)[0], args.threads)
        with Simulation.from_checkpoint(args.checkpoint) as sim:
            until = sim.end_time if args.until is None else args.until
            if not until > sim.time:
                raise UsageError(f"the checkpoint is at t = {sim.time:g}, not before the "
                                 f"final time {until:g}; pass a later --until.")
            home = Path(args.checkpoint).parent
            out = Path(args.out) if args.out else home
            same = out.resolve() == home.resolve()
            stop.check()
            return _drive(RunFolder(out, sim, resume=same), until, args.quiet, stop)


def _info(args) -> int:
    import taichi as ti
    ti.set_logging_level(ti.ERROR)
    for name, version in versions().items():
        print(f"{name} {version}")
    cuda = "available" if ti.lang.misc.is_arch_supported(ti.cuda) else "not available"
    print(f"arch: cpu (default); gpu: CUDA {cuda}")
    print(f"threads: {backend.default_threads()}")
    mpi = "available" if mpi_available() else "not available (pip install '.[mpi]')"
    print(f"MPI: {mpi}; ranks: {launched_ranks()}")
    return 0


def _studies(args) -> int:
    from .studies.builtin import STUDIES
    width = max(len(name) for name in STUDIES)
    for name, study in STUDIES.items():
        print(f"{name:<{width}}  {study.description}")
    return 0


def _study(args) -> int:
    from .studies.builtin import STUDIES
    from .studies.study import run_study, write_results
    study = STUDIES.get_named(args.name)
    out = Path(args.out) if args.out else Path("studies") / study.name
    started = wallclock.perf_counter()
    rows = run_study(study, quick=args.quick, progress=None if args.quiet else print)
    orders = write_results(study, rows, out)
    for method in study.methods:
        order = orders[method.name]
        shown = "n/a" if order is None else f"{order:.2f}"
        print(f"{study.name} {method.name}: rate = {shown} (expected {method.expected_order:g})")
    print(f"results in {out} ({wallclock.perf_counter() - started:.0f} s)")
    return 0


# -- running --------------------------------------------------------------------
def default_folder(name: str) -> Path:
    """runs/<name>-<timestamp>, with a suffix when that folder exists already."""
    base = Path("runs") / f"{name}-{datetime.now():%Y%m%d-%H%M%S}"
    path, n = base, 1
    while path.exists():
        n += 1
        path = base.with_name(f"{base.name}-{n}")
    return path


class Progress:
    """A progress bar over simulated time, with steps/s and the remaining wall time."""

    def __init__(self, sim, until: float, enabled: bool):
        self.first_step = sim.step_count
        self.started = wallclock.perf_counter()
        self.bar = tqdm(total=until, initial=sim.time, disable=not enabled, file=sys.stderr,
                        bar_format="{percentage:3.0f}%|{bar}| t = {n:.4g}/{total:.4g} "
                                   "[{elapsed}<{remaining}{postfix}]")

    def update(self, sim) -> None:
        rate = (sim.step_count - self.first_step) / (wallclock.perf_counter() - self.started)
        self.bar.set_postfix_str(f"{rate:.1f} steps/s", refresh=False)
        self.bar.update(sim.time - self.bar.n)

    def close(self) -> None:
        self.bar.close()


class StopSignals:
    """``with StopSignals() as stop:`` SIGINT and SIGTERM set a flag instead of
    stopping the process; :meth:`check` (a callback between two steps) raises
    :class:`~taichi_mr.io.run_folder.Interrupted` once one has arrived, so a run
    stops on a completed step and is never checkpointed mid-step. A second signal
    raises at once (``graceful=False``). The previous handlers come back on exit.
    Outside the main thread (where Python allows no handlers) nothing is changed.
    """

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self):
        self.received = None
        self._previous = {}

    def __enter__(self) -> "StopSignals":
        try:
            for signum in self.SIGNALS:
                self._previous[signum] = signal.signal(signum, self._handle)
        except ValueError:         # not the main thread
            self._restore()
        return self

    def __exit__(self, *exc) -> None:
        self._restore()

    def _restore(self) -> None:
        while self._previous:
            signum, handler = self._previous.popitem()
            signal.signal(signum, handler)

    def _handle(self, signum, frame) -> None:
        if self.received is not None:
            raise Interrupted(signum, graceful=False)
        self.received = signum

    def check(self, sim=None) -> None:
        """Raise Interrupted when a signal has arrived (call between steps); on many
        ranks, on every rank once one has it, so that all stop after the same step."""
        received = int(world().max(float(self.received or 0)))
        if received:
            raise Interrupted(received)


def _located(err: NumericalError, sim) -> NumericalError:
    """The error, one line, naming the step and time where the run stopped (the
    core's messages do; this covers any that does not). For the command's stderr
    line; summary.json keeps the message as raised, beside its own step and time."""
    message = " ".join(str(err).split())
    if not re.search(r"\bstep \d+", message):
        message = (f"{message.rstrip('.;')} (the run stopped at step {sim.step_count}, "
                   f"t = {sim.time:.6g}).")
    elif message == str(err):
        return err
    located = type(err)(message)
    located.__cause__ = err.__cause__
    return located


# NaN and Inf stop a run with one line of their own (NumericalError), so NumPy's
# floating-point warnings on the way there, or in the last step's outputs, would only
# repeat it
@np.errstate(all="ignore")
def _drive(folder: RunFolder, until: float, quiet: bool, stop: StopSignals | None = None) -> int:
    sim = folder.sim
    quiet = quiet or not world().root
    progress = Progress(sim, until, enabled=not quiet and sys.stderr.isatty())
    callbacks = folder.callbacks() + [Callback(progress.update, 1)]
    if stop is not None:
        callbacks.append(Callback(stop.check, 1))     # last: after the step's outputs
    try:
        if stop is not None:
            stop.check()
        sim.run(until, callbacks=callbacks)
    except (TaichiMRError, KeyboardInterrupt) as err:
        progress.close()
        folder.finish(err)        # raises instead when the final outputs fail
        if isinstance(err, NumericalError):   # summary.json has the step and time
            raise _located(err, sim) from None
        raise
    progress.close()
    folder.finish()
    if not quiet:
        print(f"{folder.path}: t = {sim.time:g} after {sim.step_count} steps "
              f"({sim.wall_time:.1f} s of stepping)")
    return 0


def _ranks():
    """The run's world, or None where MPI cannot start (the error says why)."""
    try:
        return world()
    except SceneError:
        return None


def _report(message: str, collective: bool = False) -> None:
    """Print an error line: once (rank 0) for one that every rank raised
    (``collective``), else from this rank."""
    ranks = _ranks()
    if ranks is None or ranks.root or not collective:
        print(f"{PROG}: {message}", file=sys.stderr)


def main(argv=None) -> int:
    """Run the command line ``argv`` (default: sys.argv[1:]); returns the exit code."""
    try:
        args = _parser().parse_args(argv)
        return args.main(args)
    except (SceneError, UsageError, NumericalError) as err:   # every rank's: printed once
        _report(f"error: {err}", collective=True)
        return 2
    except TaichiMRError as err:
        _report(f"error: {err}")
        _abort(2)                   # this rank alone may have stopped: stop the others
        return 2
    except OSError as err:
        _report(f"error: {err}")
        _abort(1)
        return 1
    except Interrupted as stop:             # every rank stops after the same step
        _report(stop.describe(), collective=True)
        return stop.exit_code
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted", file=sys.stderr)
        return 130


def _abort(code: int) -> None:
    """Stop every rank with ``code`` (MPI_Abort), where several run."""
    ranks = _ranks()
    if ranks is not None:
        ranks.abort(code)


if __name__ == "__main__":
    sys.exit(main())
