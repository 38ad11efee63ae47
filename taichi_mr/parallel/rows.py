"""Lattice rows partitioned over ranks, and dense row chunks routed between them.

Every distributed array here is a range of a lattice's rows (axis 0) with all of a
box's columns. A :class:`Rows` partition gives each rank one contiguous range;
:func:`add_rows` sums every rank's chunk into the ranks that own its rows (the
deposits of particles near a cut, and particles that crossed one: remeshing is the
migration), and :func:`take_rows` reads any rows of a partitioned field (the ghost
rows an interpolation or a difference reads). Both are point-to-point messages
between the ranks whose rows overlap: neighbours, for stencils narrower than a slab.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Rows:
    """Rows [bounds[r], bounds[r + 1]) belong to rank r."""

    bounds: tuple

    def of(self, rank: int) -> tuple:
        """(first, end) of a rank's rows."""
        return self.bounds[rank], self.bounds[rank + 1]

    def clipped(self, first: int, end: int) -> "Rows":
        """The same cuts, inside rows [first, end)."""
        return Rows(tuple(min(max(b, first), end) for b in self.bounds))


def even_rows(first: int, end: int, size: int, unit: int = 1) -> Rows:
    """Rows [first, end) cut into ``size`` ranges of whole ``unit``s, as even as they
    go (the first ranks one unit more)."""
    units = -(-(end - first) // unit)
    q, r = divmod(units, size)
    cuts = [first + unit * (q * k + min(k, r)) for k in range(size + 1)]
    return Rows(tuple(min(c, end) for c in cuts))


def balanced_rows(counts: np.ndarray, size: int, unit: int) -> Rows | None:
    """Rows [0, unit * len(counts)) cut between whole units of ``unit`` rows into
    ``size`` ranges holding about equal shares of ``counts`` (the particles in each
    unit); None when the counts are all zero."""
    total = counts.sum()
    if not total > 0:
        return None
    before = np.concatenate([[0], np.cumsum(counts)])      # particles before each unit
    cuts = np.searchsorted(before, total * np.arange(1, size) / size)
    return Rows((0,) + tuple(int(c) * unit for c in cuts) + (unit * len(counts),))


def _overlap(a: tuple, b: tuple) -> tuple | None:
    first, end = max(a[0], b[0]), min(a[1], b[1])
    return (first, end) if first < end else None


def _pieces(first: int, end: int, period: int | None) -> list:
    """The rows [first, end) as (first, end, offset) ranges of lattice rows, ``offset``
    the first one's place in [first, end): one range, or with a ``period`` (a
    periodic lattice's rows) the ranges that wrap into [0, period)."""
    if period is None:
        return [(first, end, 0)] if end > first else []
    out = []
    for k in range(first // period, -(-end // period)):
        a, b = max(first, k * period), min(end, (k + 1) * period)
        out.append((a - k * period, b - k * period, a - first))
    return out


def add_rows(world, values: np.ndarray, first: int, target: Rows,
             period: int | None = None) -> np.ndarray:
    """This rank's rows of ``target``: the sum over ranks of each rank's ``values``
    (rows [first, first + len(values)), wrapped into [0, ``period``) on a periodic
    lattice) where they fall in them."""
    mine = target.of(world.rank)
    out = np.zeros((mine[1] - mine[0],) + values.shape[1:])
    pieces = world.gather(_pieces(first, first + len(values), period))
    sends = []
    for rank in range(world.size):
        for a, b, offset in pieces[world.rank]:
            rows = _overlap((a, b), target.of(rank))
            if rows is None:
                continue
            part = values[offset + rows[0] - a:offset + rows[1] - a]
            if rank == world.rank:
                out[rows[0] - mine[0]:rows[1] - mine[0]] += part
            else:
                sends.append(world.comm.Isend(np.ascontiguousarray(part), dest=rank,
                                              tag=11))
                world.sent["halo"] += part.nbytes
    for rank in range(world.size):
        for a, b, _ in pieces[rank] if rank != world.rank else ():
            rows = _overlap((a, b), mine)
            if rows is not None:
                received = np.empty((rows[1] - rows[0],) + values.shape[1:])
                world.comm.Recv(received, source=rank, tag=11)
                out[rows[0] - mine[0]:rows[1] - mine[0]] += received
    for request in sends:
        request.Wait()
    return out


def take_rows(world, values: np.ndarray, source: Rows, first: int, end: int,
              period: int | None = None) -> np.ndarray:
    """Rows [first, end) (wrapped into [0, ``period``) on a periodic lattice) of the
    field of which each rank holds its rows of ``source`` in ``values`` (0 on rows no
    rank holds)."""
    mine = source.of(world.rank)
    out = np.zeros((end - first,) + values.shape[1:])
    wanted = world.gather(_pieces(first, end, period))
    sends = []
    for rank in range(world.size):
        for a, b, offset in wanted[rank]:
            rows = _overlap(mine, (a, b))
            if rows is None:
                continue
            part = values[rows[0] - mine[0]:rows[1] - mine[0]]
            if rank == world.rank:
                out[offset + rows[0] - a:offset + rows[1] - a] = part
            else:
                sends.append(world.comm.Isend(np.ascontiguousarray(part), dest=rank,
                                              tag=12))
                world.sent["halo"] += part.nbytes
    for rank in range(world.size):
        for a, b, offset in wanted[world.rank] if rank != world.rank else ():
            rows = _overlap(source.of(rank), (a, b))
            if rows is not None:
                world.comm.Recv(out[offset + rows[0] - a:offset + rows[1] - a],
                                source=rank, tag=12)
    for request in sends:
        request.Wait()
    return out
