"""The processes of a run: one rank, or the MPI world ``mpiexec`` started.

MPI is optional (``pip install ".[mpi]"``). mpi4py is imported only when the process
was started by an MPI launcher with more than one rank (Open MPI's and MPICH's
environment variables say so), so a serial run never initialises MPI.
"""

from __future__ import annotations

import importlib.util
import os
import sys

import numpy as np

LAUNCHER_SIZE = ("OMPI_COMM_WORLD_SIZE", "PMI_SIZE", "PMIX_SIZE", "MPI_LOCALNRANKS")


def mpi_available() -> bool:
    """Whether mpi4py and mpi4py-fft are installed (the ``mpi`` extra)."""
    return all(importlib.util.find_spec(name) is not None for name in ("mpi4py", "mpi4py_fft"))


def launched_ranks() -> int:
    """The ranks an MPI launcher says this process is one of (1 without one)."""
    for name in LAUNCHER_SIZE:
        if os.environ.get(name, "").isdigit():
            return int(os.environ[name])
    return 1


class World:
    """The ranks of the run: ``rank``, ``size`` and the reductions the models use (the
    identity on one rank, MPI collectives on several)."""

    def __init__(self, comm=None):
        self.comm = comm
        self.rank = 0 if comm is None else comm.Get_rank()
        self.size = 1 if comm is None else comm.Get_size()
        # bytes this rank sent to others, by kind ("halo": rows routed between slabs,
        # "transpose": the distributed FFTs' redistributions)
        self.sent = {"halo": 0, "transpose": 0}

    @property
    def root(self) -> bool:
        """Whether this rank writes the run's files (rank 0)."""
        return self.rank == 0

    def sum(self, values):
        """The sum over ranks of a number or an array (every rank gets it)."""
        return self._reduce(values, "SUM")

    def max(self, values):
        """The largest over ranks of a number or an array."""
        return self._reduce(values, "MAX")

    def min(self, values):
        """The smallest over ranks of a number or an array."""
        return self._reduce(values, "MIN")

    def _reduce(self, values, op: str):
        if self.comm is None:
            return values
        from mpi4py import MPI
        array = np.array(values, dtype=np.float64)
        out = np.empty_like(array)
        self.comm.Allreduce(array, out, op=getattr(MPI, op))
        return float(out) if np.ndim(values) == 0 else out

    def share(self, value):
        """Rank 0's ``value`` (a small Python object), on every rank."""
        return value if self.comm is None else self.comm.bcast(value, root=0)

    def gather(self, value) -> list:
        """Every rank's ``value`` (a small Python object), on every rank."""
        return [value] if self.comm is None else self.comm.allgather(value)

    def abort(self, code: int) -> None:
        """Stop every rank (after this one has printed why)."""
        sys.stderr.flush()
        if self.comm is not None:
            self.comm.Abort(code)


_WORLD: World | None = None


def world() -> World:
    """The run's world: MPI's when launched on several ranks, else one rank."""
    global _WORLD
    if _WORLD is None:
        comm = None
        if launched_ranks() > 1:
            if not mpi_available():
                from ..errors import SceneError
                raise SceneError("this process is one of several MPI ranks, but mpi4py "
                                 "and mpi4py-fft are not installed; pip install the "
                                 "'mpi' extra (docs/parallel.md).")
            from mpi4py import MPI
            comm = MPI.COMM_WORLD
        _WORLD = World(comm)
    return _WORLD
