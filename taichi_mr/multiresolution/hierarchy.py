"""Nested particle levels (AMR style) and their refinement by multiresolution detail.

Level l has spacing h / 2^l; all levels share one origin, so node i of level l sits
where node 2i of level l+1 sits, and block (bi, bj) of level l covers blocks
(2bi..2bi+1, 2bj..2bj+1) of level l+1. Each level is a :class:`Level` of its own
(sparse blocks in its own Taichi tree).

The vorticity is the *sum* of the levels' fields: every particle belongs to exactly
one level, so circulation and moments are sums over levels and each transfer between
levels conserves them. ``refined[l]`` flags the blocks of level l whose area belongs
to level l+1. :meth:`Hierarchy.synchronize` splits the field between each pair of
levels anew after every step: the coarse level keeps a share chi of the coarse-scale
content (chi = 1 on its own area, falling smoothly to 0 inside the refined blocks over
the buffer, where the field has no fine detail) and the fine level the rest of the
composite. Both shares are smooth, so each level's remeshing errors stay small where
they overlap (a sharp cut between the shares would make each rough, and their
remeshing errors would not cancel). The split uses the kernel's prolongation and a
lifting restriction (interpolating wavelets with an update step: exact on prolonged
data), both conservative. The fine level keeps values in a ring of one block around
its area, where the coarse share's field fades in.

Refinement (:meth:`Hierarchy.adapt`) reads the composite field at the nodes of each
level and measures its detail: the difference between the field and its prediction
from the even nodes by the remeshing kernel's interpolation (interpolating wavelets).
A block is refined where the detail exceeds ``refine_tolerance`` times max |omega| and
coarsened where it stays below ``coarsen_tolerance``; refined areas are widened by a
buffer of blocks, and coarser levels are widened to hold every finer level with that
buffer, so levels nest properly.
"""

from __future__ import annotations

import functools

import numpy as np
from scipy import ndimage

from ..errors import CapacityError, SceneError
from ..kernels.remeshing import get_remesh_kernel
from ..lattice import support
from ..lattice.level import Level

# Largest index range per axis of the finest level (int32 indices and dense block maps).
MAX_FINE_NODES = 65536
# Bytes per block of index range held densely per level (block maps, pointer cells).
DENSE_BYTES_PER_BLOCK = 24


def dense_block_bytes(capacity: int, count: int, block: int) -> int:
    """Bytes the block maps of ``count`` levels take: level l has capacity 2^l nodes per
    axis in blocks of ``block``, each block held densely."""
    return sum((capacity * 2**l // block) ** 2 for l in range(count)) * DENSE_BYTES_PER_BLOCK


@functools.lru_cache(maxsize=None)
def interpolation_weights(kernel_name: str) -> tuple:
    """W(m + 1/2), m = 0 ... S - 1: the weights of the even nodes k - m and k + 1 + m
    in the interpolation at k + 1/2."""
    kernel = get_remesh_kernel(kernel_name)
    return tuple(float(kernel.weight_numpy(np.array(m + 0.5))) for m in range(kernel.support))


def upsample(values: np.ndarray, kernel, axis: int) -> np.ndarray:
    """Interpolate ``values`` onto a lattice twice as fine along ``axis`` (even output
    nodes are the input nodes, odd ones the kernel interpolation between them)."""
    shape = list(values.shape)
    shape[axis] *= 2
    out = np.empty(shape)
    even, odd = _alternate(out, axis)
    even[...] = values
    # odd node k + 1/2 takes nodes k - m and k + 1 + m: offsets 1 - S ... S
    ndimage.correlate1d(values, _symmetric_weights(kernel.name), axis=axis, output=odd,
                        mode="constant", origin=-1)
    return out


def _alternate(values: np.ndarray, axis: int):
    """Views of the even and the odd nodes of ``values`` along ``axis``."""
    index = [slice(None)] * values.ndim
    index[axis] = slice(0, None, 2)
    even = values[tuple(index)]
    index[axis] = slice(1, None, 2)
    return even, values[tuple(index)]


@functools.lru_cache(maxsize=None)
def _symmetric_weights(kernel_name: str) -> np.ndarray:
    """W(S - 1/2), ..., W(1/2), W(1/2), ..., W(S - 1/2): the interpolation weights of
    the 2 S even nodes around an odd one, in order."""
    weights = np.array(interpolation_weights(kernel_name))
    return np.r_[weights[::-1], weights]


def lift_restrict(values: np.ndarray, kernel, axis: int) -> np.ndarray:
    """Conservative restriction along ``axis`` by lifting (Sweldens 1996): the details
    of the odd nodes against the kernel's interpolation from the even nodes update the
    even nodes with half the prediction weights. Restriction undoes :func:`upsample`
    exactly (prolonged data have no details) and keeps the discrete moments 0..3
    (sum f n^p = 2 sum c (2k)^p), so circulation and impulses survive it."""
    values = np.moveaxis(values, axis, 0)
    if values.shape[0] % 2:
        values = np.concatenate([values, np.zeros((1,) + values.shape[1:])])
    even, odd = values[0::2], values[1::2]
    s = kernel.support
    n = even.shape[0]
    zeros = np.zeros((s,) + even.shape[1:])
    padded = np.concatenate([zeros, even, zeros])
    weights = interpolation_weights(kernel.name)
    detail = odd.copy()
    for m, w in enumerate(weights):
        detail -= w * (padded[s - m:s - m + n] + padded[s + 1 + m:s + 1 + m + n])
    padded = np.concatenate([zeros, detail, zeros])
    coarse = even.copy()
    for m, w in enumerate(weights):
        # even node k takes the details of odd nodes k - 1 - m and k + m
        coarse += 0.5 * w * (padded[s - 1 - m:s - 1 - m + n] + padded[s + m:s + m + n])
    return np.moveaxis(coarse, 0, axis)


def dilated(flags: np.ndarray, radius: int) -> np.ndarray:
    """``flags`` dilated by a square of ``radius`` cells (binary dilation on the
    bounding box of the set cells only: the maps span whole levels)."""
    rows, cols = np.nonzero(flags)
    if not len(rows):
        return flags.copy()
    r0, c0 = max(rows.min() - radius, 0), max(cols.min() - radius, 0)
    r1, c1 = rows.max() + radius + 1, cols.max() + radius + 1
    out = np.zeros_like(flags)
    out[r0:r1, c0:c1] = ndimage.binary_dilation(
        flags[r0:r1, c0:c1], structure=np.ones((2 * radius + 1,) * 2, dtype=bool))
    return out


def doubled(flags: np.ndarray) -> np.ndarray:
    """A block map on the lattice twice finer: each block's flag on its four children."""
    return flags.repeat(2, axis=0).repeat(2, axis=1)


def block_max(values: np.ndarray, block: int) -> np.ndarray:
    """Max of |values| over each block x block tile (shape divisible by block)."""
    nx, ny = values.shape
    return np.abs(values).reshape(nx // block, block, ny // block, block).max(axis=(1, 3))


class Hierarchy:
    """``count`` nested levels of spacing h / 2^l around ``center`` (``storage``: the
    ``stages`` and ``rates`` each keeps, see :class:`~taichi_mr.lattice.level.Level`)."""

    def __init__(self, h: float, center, capacity: int, count: int, block: int,
                 kernel_name: str, buffer: int, **storage):
        fine_nodes = capacity * 2 ** (count - 1)
        if fine_nodes > MAX_FINE_NODES:
            raise SceneError(
                f"multiresolution.levels = {count} with domain.capacity = {capacity} gives "
                f"the finest level {fine_nodes} nodes per axis (at most {MAX_FINE_NODES}); "
                "lower the levels or the capacity.")
        dense = dense_block_bytes(capacity, count, block)
        if dense > 2**31:
            raise CapacityError(
                f"the hierarchy's block maps would take {dense / 2**30:.1f} GiB; lower "
                "multiresolution.levels or domain.capacity.")
        self.kernel = get_remesh_kernel(kernel_name)
        self.block = block
        self.buffer = buffer
        origin = (center[0] - capacity // 2 * h, center[1] - capacity // 2 * h)
        self.levels: list[Level] = []
        try:
            for l in range(count):
                n = capacity * 2**l
                self.levels.append(Level(h / 2**l, origin, (n, n), index=l, block=block,
                                         **storage))
        except BaseException:
            self.close()
            raise
        self.refined = [np.zeros(level.blocks, dtype=bool) for level in self.levels[:-1]]
        self.required = None    # per level but the last, blocks refined whatever the detail
        self.measured = None    # per level but the last, blocks whose detail counts
        self._kept = [None] + [np.zeros(level.blocks, dtype=bool) for level in self.levels[1:]]
        self._tapers = {}       # level -> (box, its refinement flags, the taper)

    def __len__(self) -> int:
        return len(self.levels)

    # -- ownership ------------------------------------------------------------------
    def kept_area(self, l: int) -> np.ndarray:
        """Blocks of level l >= 1 that keep their values: the refined area of level l-1
        and a ring of one block, where the coarser kernel's field fades out."""
        return dilated(doubled(self.refined[l - 1]), 1)

    def set_refined(self, flags: list) -> None:
        """Install new refinement flags (one boolean block map per level but the last)."""
        for l, f in enumerate(flags):
            self.refined[l] = f
            self.levels[l].storage.block_refined.from_numpy(f.astype(np.uint8))
            self._kept[l + 1] = self.kept_area(l + 1)

    def synchronize(self) -> None:
        """Split the field between every pair of levels anew (conservative; see
        :meth:`_split`), from the finest pair to the coarsest."""
        for l in range(len(self.levels) - 1, 0, -1):
            self._split(l)

    def taper(self, l: int, box) -> np.ndarray:
        """The share chi of level l on its nodes in ``box`` (level-l units): 1 on the
        area it owns, falling smoothly (a cosine over ``ramp`` nodes) to 0 inside its
        refined blocks. Read-only; kept while the box and its blocks' flags hold (in
        the elliptical vortex's AMR run 7 of 20 steps compute it)."""
        i0, j0, nx, ny = box
        b = self.block
        flags = self.refined[l][i0 // b:-(-(i0 + nx) // b), j0 // b:-(-(j0 + ny) // b)]
        kept = self._tapers.get(l)
        if kept is not None and kept[0] == tuple(box) and np.array_equal(kept[1], flags):
            return kept[2]
        taper = self._taper(flags, box)
        taper.flags.writeable = False
        self._tapers[l] = (tuple(box), flags.copy(), taper)
        return taper

    def _taper(self, flags, box) -> np.ndarray:
        """The taper of :meth:`taper` from the refinement flags of the blocks under
        ``box``."""
        i0, j0, nx, ny = box
        b = self.block
        refined = np.kron(flags, np.ones((b, b), dtype=bool))
        refined = refined[i0 % b:i0 % b + nx, j0 % b:j0 % b + ny]
        if not refined.any():
            return np.ones((nx, ny))
        depth = ndimage.distance_transform_edt(refined)
        ramp = self.buffer * b / 2
        return np.where(depth >= ramp, 0.0, 0.5 * (1 + np.cos(np.pi * depth / ramp)))

    def _split(self, l: int) -> None:
        """Give level l-1 the share chi T of the coarse-scale content T (its values plus
        the lifting restriction of level l's) and level l the rest of the composite.

        With v and c the two levels' values and T = c + R v: the parent becomes chi T and
        level l becomes v + P (c - chi T), P the prolongation, so the composite P c + v
        is unchanged and both shares are smooth (chi ramps inside the refined area,
        where the field has no fine detail: the buffer). What level l would hold outside
        its kept blocks (fine detail carried out of them) goes to the parent by lifting.
        Circulation and impulses are kept exactly: P and the lifting conserve them."""
        level, parent = self.levels[l], self.levels[l - 1]
        b = self.block
        fine = support.active_node_bounds(level)
        rows, cols = np.nonzero(self.refined[l - 1])
        bounds = [] if fine is None else [fine]
        if len(rows):
            bounds.append((rows.min() * 2 * b, cols.min() * 2 * b,
                           (rows.max() + 1) * 2 * b, (cols.max() + 1) * 2 * b))
        if not bounds:
            return
        pad = 2 * b     # zero margin for the lifting and prolongation stencils
        n = level.shape[0]
        i0 = max(min(x[0] for x in bounds) - pad, 0)
        j0 = max(min(x[1] for x in bounds) - pad, 0)
        i1 = min(max(x[2] for x in bounds) + pad, n)
        j1 = min(max(x[3] for x in bounds) + pad, n)
        box = (i0 // 2, j0 // 2, (i1 - i0) // 2, (j1 - j0) // 2)
        values = support.read_dense(level, i0, j0, i1 - i0, j1 - j0)
        coarse = support.read_dense(parent, *box)
        total = coarse + self._restrict(values)
        share = self.taper(l - 1, box) * total
        split = values + self._prolong(coarse - share)
        kept = self._kept[l][i0 // b:i1 // b, j0 // b:j1 // b].repeat(b, 0).repeat(b, 1)
        outside = split * ~kept
        if outside.any():       # most steps carry nothing out (60% on the elliptical vortex)
            share += self._restrict(outside)
        support.add_dense(parent, share - coarse, box[0], box[1])
        support.add_dense(level, split - outside - values, i0, j0)

    def _restrict(self, values: np.ndarray) -> np.ndarray:
        return lift_restrict(lift_restrict(values, self.kernel, 0), self.kernel, 1)

    def _prolong(self, values: np.ndarray) -> np.ndarray:
        return upsample(upsample(values, self.kernel, 0), self.kernel, 1)

    # -- geometry -------------------------------------------------------------------
    def bounds(self, l: int, first: int = 0, nodes=None):
        """Node bounds (i0, j0, i1, j1) in level-l units of the union of the active
        blocks of levels ``first`` and finer, or None when none holds vorticity;
        ``nodes``: every level's :func:`~taichi_mr.lattice.support.active_node_bounds`,
        if known."""
        out = None
        for k, level in enumerate(self.levels):
            if k < first:
                continue
            b = support.active_node_bounds(level) if nodes is None else nodes[k]
            if b is None:
                continue
            b = np.asarray(b, dtype=np.int64)
            if k >= l:
                r = 2 ** (k - l)
                b = np.array([b[0] // r, b[1] // r, -(-b[2] // r), -(-b[3] // r)])
            else:
                b = b * 2 ** (l - k)
            out = b if out is None else np.r_[np.minimum(out[:2], b[:2]),
                                               np.maximum(out[2:], b[2:])]
        return None if out is None else tuple(int(v) for v in out)

    def composite(self, l: int, box) -> np.ndarray:
        """The composite vorticity (the sum of every level's field) at the nodes of level
        l in ``box`` = (i0, j0, nx, ny), level-l units, i0 and j0 even."""
        i0, j0, nx, ny = box
        total = support.read_dense(self.levels[l], i0, j0, nx, ny)
        for k in range(len(self.levels)):
            if k == l:
                continue
            if k > l:   # interpolating kernels: the fine field at a coarse node is its value
                r = 2 ** (k - l)
                total += support.read_dense(self.levels[k], i0 * r, j0 * r, nx * r,
                                            ny * r)[::r, ::r]
                continue
            r = 2 ** (l - k)
            pad = self.kernel.support + 1
            ci0, cj0 = i0 // r - pad, j0 // r - pad
            values = support.read_dense(self.levels[k], ci0, cj0, nx // r + 2 * pad + 1,
                                        ny // r + 2 * pad + 1)
            for _ in range(l - k):
                values = self._prolong(values)
            a, b = i0 - ci0 * r, j0 - cj0 * r
            total += values[a:a + nx, b:b + ny]
        return total

    def outlines(self) -> list:
        """Per level l >= 1: (x, y, area) with area the blocks of level l - 1 that level l
        owns, at the block centres (x, y); figures draw its 0.5 contour."""
        out = []
        for l, flags in enumerate(self.refined):
            level = self.levels[l]
            rows, cols = np.nonzero(flags)
            if not len(rows):
                continue
            r0, c0 = max(rows.min() - 1, 0), max(cols.min() - 1, 0)
            area = flags[r0:rows.max() + 2, c0:cols.max() + 2]
            b = level.block
            x, y = level.node_positions((np.arange(area.shape[0])[:, None] + r0 + 0.5) * b,
                                        (np.arange(area.shape[1])[None, :] + c0 + 0.5) * b)
            out.append((*np.broadcast_arrays(x, y), area))
        return out

    def block_box(self, l: int, margin_blocks: int = 1):
        """A box of whole blocks of level l (level-l units) holding all vorticity."""
        bounds = self.bounds(l)
        if bounds is None:
            return None
        b = self.block
        pad = margin_blocks * b
        i0 = (bounds[0] // b) * b - pad
        j0 = (bounds[1] // b) * b - pad
        i1 = -(-bounds[2] // b) * b + pad
        j1 = -(-bounds[3] // b) * b + pad
        n = self.levels[l].shape[0]
        i0, j0, i1, j1 = max(i0, 0), max(j0, 0), min(i1, n), min(j1, n)
        return i0, j0, i1 - i0, j1 - j0

    # -- refinement -----------------------------------------------------------------
    def detail(self, field: np.ndarray, indicator: str = "detail") -> np.ndarray:
        """Per-block indicator of a level from its composite ``field`` on a box of whole
        blocks: the largest interpolating-wavelet detail, or h |grad omega|."""
        if indicator == "gradient":
            gx, gy = np.gradient(field)
            return block_max(np.hypot(gx, gy), self.block)
        coarse = field[0::2, 0::2]
        predicted = self._prolong(coarse)
        return block_max(field - predicted[:field.shape[0], :field.shape[1]], self.block)

    def adapt(self, refine_tolerance: float, coarsen_tolerance: float,
              indicator: str = "detail", peak: float | None = None) -> dict:
        """Update the refinement flags from the detail of every level (and the
        ``required`` blocks), nest them with the buffer, and move the values to their
        new owners. Returns block counts."""
        count = len(self.levels)
        if count == 1:
            return {}
        boxes = [self.block_box(l) for l in range(count - 1)]
        if boxes[0] is None and self.required is None:
            return {}
        fields = [] if boxes[0] is None else [self.composite(l, box)
                                              for l, box in enumerate(boxes)]
        if peak is None and fields:
            peak = np.abs(fields[0]).max()
        flags = []
        for l in range(count - 1):
            new = (np.zeros_like(self.refined[l]) if self.required is None
                   else self.required[l].copy())
            if fields:
                new |= self._detail_flags(l, boxes[l], fields[l], indicator,
                                          refine_tolerance, coarsen_tolerance,
                                          max(peak, 1e-300))
            if l > 0:   # a level refines only inside its own area
                new &= doubled(flags[l - 1])
            flags.append(self._widen(new))
        for l in range(count - 2, 0, -1):   # coarser levels hold finer ones with a buffer
            parent = flags[l].reshape(
                flags[l].shape[0] // 2, 2, flags[l].shape[1] // 2, 2).any(axis=(1, 3))
            flags[l - 1] |= self._widen(parent)
        self.set_refined(flags)
        self.synchronize()
        return {f"refined_blocks_{l}": int(f.sum()) for l, f in enumerate(flags)}

    def _detail_flags(self, l: int, box, field, indicator: str, refine_tolerance: float,
                      coarsen_tolerance: float, scale: float) -> np.ndarray:
        """Blocks of level l the detail of its composite ``field`` on ``box`` refines
        (above ``refine_tolerance`` of ``scale``, or refined and not below
        ``coarsen_tolerance``)."""
        old = self.refined[l]
        new = np.zeros_like(old)
        i0, j0, nx, ny = box
        d = self.detail(field, indicator) / scale
        b = self.block
        view = (slice(i0 // b, (i0 + nx) // b), slice(j0 // b, (j0 + ny) // b))
        new[view] = (d > refine_tolerance) | (old[view] & (d >= coarsen_tolerance))
        if self.measured is not None:
            new &= self.measured[l]
        return new

    def require(self, near) -> None:
        """Blocks that stay refined whatever their detail: on every level but the
        finest, those whose nodes may lie where ``near(x, y, reach)`` is true (block
        centres x, y and their half-diagonal ``reach``), so that the finest level owns
        that region."""
        self.required = []
        for level in self.levels[:-1]:
            b = self.block
            bi, bj = np.arange(level.blocks[0]), np.arange(level.blocks[1])
            x, y = level.node_positions((bi[:, None] + 0.5) * b - 0.5,
                                        (bj[None, :] + 0.5) * b - 0.5)
            x, y = np.broadcast_arrays(x, y)
            self.required.append(near(x, y, (b - 1) * level.h / np.sqrt(2)))

    def measure_inside(self, window) -> None:
        """Refine by detail only the blocks well inside the outflow ``window`` ((x0, x1),
        (y0, y1), either pair None). Each level releases its blocks beyond the window
        whole, so its field stops at a block's edge beyond the window's, and that cut
        has a large detail of its own on every level: the prolongation spreads a
        coarse cut over S coarse spacings, the detail reads 2 S spacings of its level.
        The blocks with nodes within (3 S + 1) coarsest spacings of the window's edge,
        or beyond it, are therefore not refined by detail (the bodies' required blocks
        still are)."""
        reach = (3 * self.kernel.support + 1) * self.levels[0].h
        shrunk = [None if b is None else (b[0] + reach, b[1] - reach) for b in window]
        self.measured = []
        for level in self.levels[:-1]:
            i0, j0, i1, j1 = support.window_nodes(level, shrunk)
            rows, cols = (np.arange(n) * self.block for n in level.blocks)
            self.measured.append(((rows >= i0) & (rows + self.block - 1 <= i1))[:, None]
                                 & ((cols >= j0) & (cols + self.block - 1 <= j1))[None, :])

    def _widen(self, flags: np.ndarray) -> np.ndarray:
        return dilated(flags, self.buffer)

    def initialize(self, vorticity, refine_tolerance: float, coarsen_tolerance: float,
                   indicator: str = "detail") -> None:
        """Sample ``vorticity(x, y)`` level by level: level 0 everywhere, each finer level
        the difference between the exact field and the coarser levels' field on its
        refined area (so the composite field equals the samples on every level's
        nodes there)."""
        for l in range(1, len(self.levels)):
            self.adapt(refine_tolerance, coarsen_tolerance, indicator)
            if not self.refined[l - 1].any():
                break
            level = self.levels[l]
            b = self.block
            kept = self.kept_area(l)
            rows, cols = np.nonzero(kept)
            i0, j0 = rows.min() * b, cols.min() * b
            i1, j1 = (rows.max() + 1) * b, (cols.max() + 1) * b
            box = (i0, j0, i1 - i0, j1 - j0)
            x, y = level.node_positions(np.arange(i0, i1)[:, None], np.arange(j0, j1)[None, :])
            residual = vorticity(x, y) - self.composite(l, box)
            residual *= np.kron(kept[i0 // b:i1 // b, j0 // b:j1 // b], np.ones((b, b)))
            own = support.read_dense(level, *box)
            support.write_dense(level, own + residual, i0, j0, threshold=0.0)

    def check_room(self, margins, nodes=None) -> None:
        """Raise CapacityError when a level's vorticity comes within its margin of the
        edge of its index range (``nodes``: every level's active nodes, if known)."""
        for l, (level, margin) in enumerate(zip(self.levels, margins)):
            b = support.active_node_bounds(level) if nodes is None else nodes[l]
            if b is None:
                continue
            n = level.shape[0]
            if min(b[0], b[1]) - margin < 0 or max(b[2], b[3]) + margin > n:
                raise CapacityError(
                    f"the vorticity reached the edge of level {level.index}'s index range "
                    f"(domain.capacity = {self.levels[0].shape[0]} nodes per axis at "
                    f"h = {self.levels[0].h:g}); raise domain.capacity.")

    def state(self) -> dict:
        """Per level ``level_<l>``: its blocks and vorticity, and, on every level but
        the finest, its refinement flags."""
        state = {}
        for l, level in enumerate(self.levels):
            state[f"level_{l}"] = support.level_state(level)
            if l < len(self.levels) - 1:
                state[f"level_{l}"]["refined"] = self.refined[l].astype(np.uint8)
        return state

    def restore(self, state: dict) -> None:
        """Take the :meth:`state` given (SceneError when its levels differ)."""
        count = len(self.levels)
        if len(state) != count:
            raise SceneError(f"holds {len(state)} levels, not the {count} its scene builds.")
        flags = []
        for l, level in enumerate(self.levels):
            stored = state[f"level_{l}"]
            support.restore_level(level, stored)
            if l < count - 1:
                flag = np.asarray(stored["refined"], dtype=bool)
                if flag.shape != level.blocks:
                    raise SceneError("its refinement flags do not fit its levels.")
                flags.append(flag)
        self.set_refined(flags)

    def close(self) -> None:
        """Give every level's storage back to the pool."""
        for level in self.levels:
            level.close()
