"""The sparse support of a level: which blocks are active, and what leaving cost.

Blocks become active where values are written (a remesh, :func:`replace_from_box`,
activates the blocks its particles' values land in). :func:`release_quiet_blocks` frees blocks whose largest |omega|
falls below a threshold relative to the level's max |omega|, and returns what they
carried (circulation and first and second moments), so that the simulation can keep a
ledger of released vorticity. Everything here works block by block: one parallel
iteration per active block, no atomics on the nodes.
"""

import math

import numpy as np
import taichi as ti

from ..errors import NumericalError, SceneError
from ..kernels.finite import is_finite


@ti.kernel
def _active_block_bounds(pointer: ti.template(), bounds: ti.types.ndarray()):
    for bi, bj in pointer:
        ti.atomic_min(bounds[0], bi)
        ti.atomic_min(bounds[1], bj)
        ti.atomic_max(bounds[2], bi + 1)
        ti.atomic_max(bounds[3], bj + 1)


def active_node_bounds(level):
    """(i0, j0, i1, j1): node range of the active blocks, or None when none is active."""
    big = np.iinfo(np.int32).max
    bounds = np.array([big, big, -1, -1], dtype=np.int32)
    _active_block_bounds(level.storage.pointer, bounds)
    if bounds[2] < 0:
        return None
    return tuple(int(b) * level.block for b in bounds)


@ti.kernel
def _flag_blocks(pointer: ti.template(), flags: ti.types.ndarray(), b0: ti.i32, c0: ti.i32):
    for bi, bj in pointer:
        flags[bi - b0, bj - c0] = 1


def active_block_map(level):
    """(b0, c0, flags): a boolean map of the active blocks over their bounding box,
    whose first block is (b0, c0); None when none is active."""
    bounds = active_node_bounds(level)
    if bounds is None:
        return None
    b0, c0, b1, c1 = (x // level.block for x in bounds)
    flags = np.zeros((b1 - b0, c1 - c0), dtype=np.uint8)
    _flag_blocks(level.storage.pointer, flags, b0, c0)
    return b0, c0, flags.astype(bool)


@ti.kernel
def _count_blocks(pointer: ti.template()) -> ti.i32:
    n = 0
    for bi, bj in pointer:
        n += 1
    return n


def held_nodes(level):
    """(i0, j0, i1, j1) of the nodes that may hold vorticity: a periodic level's whole
    lattice, an unbounded level's active blocks (None when none is active)."""
    if level.periodic:
        return (0, 0, *level.shape)
    return active_node_bounds(level)


def active_block_count(level) -> int:
    """Number of active leaf blocks of the level."""
    return int(_count_blocks(level.storage.pointer))


@ti.kernel
def _block_peaks(pointer: ti.template(), omega: ti.template(), peak: ti.template(),
                 block: ti.template()) -> ti.f64:
    largest = 0.0
    for bi, bj in pointer:
        m = 0.0
        for a, b in ti.ndrange(block, block):
            w = ti.abs(ti.cast(omega[bi * block + a, bj * block + b], ti.f64))
            if not is_finite(w):       # NaN and Inf are never quiet
                w = ti.math.inf
            m = ti.max(m, w)
        peak[bi, bj] = m
        ti.atomic_max(largest, m)
    return largest


@ti.kernel
def _release(pointer: ti.template(), omega: ti.template(), peak: ti.template(),
             block: ti.template(), threshold: ti.f64, kept: ti.types.ndarray(),
             ledger: ti.types.ndarray()):
    for bi, bj in pointer:
        i0 = bi * block
        j0 = bj * block
        outside = (i0 + block - 1 < kept[0] or i0 > kept[2]
                   or j0 + block - 1 < kept[1] or j0 > kept[3])
        if peak[bi, bj] < threshold or outside:
            for a, b in ti.ndrange(block, block):
                i = bi * block + a
                j = bj * block + b
                w = ti.cast(omega[i, j], ti.f64)
                ledger[0] += w
                ledger[1] += w * i
                ledger[2] += w * j
                ledger[3] += w * (i * i + j * j)
            ledger[4] += 1
            ti.deactivate(pointer, [bi, bj])


def level_peak(level) -> float:
    """max |omega| of the level (inf when it holds NaN or Inf); fills the block peaks."""
    s = level.storage
    return float(_block_peaks(s.pointer, s.omega, s.block_peak, level.block))


def release_quiet_blocks(level, relative_threshold: float,
                         reference: float | None = None, window=None) -> dict:
    """Free blocks with max |omega| < relative_threshold * reference (default: the
    level's max |omega|; a hierarchy passes the max over its levels, so that a level
    holding only zeros is emptied, and has taken each level's :func:`level_peak`
    since its last change: the block peaks it fills are the ones compared here), and,
    given a ``window`` ((x0, x1), (y0, y1)) in physical units (either pair None for no
    bound on that axis), every block whose nodes all lie outside it.

    Returns the released circulation, linear moments (sum x w h^2, sum y w h^2) and
    second moment (sum |x|^2 w h^2) in physical units, and the number of blocks.
    """
    s = level.storage
    if reference is None:
        reference = level_peak(level)
    kept = window_nodes(level, window)
    ledger = np.zeros(5)
    threshold = relative_threshold * reference if reference > 0 else 0.0
    if threshold > 0 or window is not None:
        _release(s.pointer, s.omega, s.block_peak, level.block, threshold, kept, ledger)
    return physical_moments(level, ledger[:4]) | {"blocks": int(ledger[4])}


def window_nodes(level, window) -> np.ndarray:
    """(i0, j0, i1, j1), inclusive, of the level's nodes inside ``window`` (see
    :func:`release_quiet_blocks`): the whole index range along an unbounded axis."""
    far = 2**30
    kept = [-far, -far, far, far]
    for axis, bounds in enumerate(window or (None, None)):
        if bounds is not None:
            lo, hi = ((b - level.origin[axis]) / level.h for b in bounds)
            kept[axis] = max(-far, min(far, math.ceil(lo)))
            kept[axis + 2] = max(-far, min(far, math.floor(hi)))
    return np.array(kept, dtype=np.int32)


RELEASED = ("circulation", "moment_x", "moment_y", "second_moment", "blocks")


def empty_ledger() -> dict:
    """A released-vorticity ledger holding nothing (the keys of RELEASED)."""
    return dict.fromkeys(RELEASED, 0.0)


def book_released(ledger: dict, released: dict, where: str) -> None:
    """Add what a release took (:func:`release_quiet_blocks`) to ``ledger``; NaN in it
    stops the run (NumericalError naming ``where``)."""
    if not math.isfinite(released["circulation"]):
        raise NumericalError(f"the vorticity field holds NaN or Inf at {where}; the run "
                             "was stopped.")
    for key, value in released.items():
        ledger[key] += value


def carry_released(ledger: dict, displacement) -> None:
    """Translate the released vorticity of ``ledger`` by ``displacement`` (dx, dy):
    released vorticity goes on with the free stream, so that the impulse of all the
    vorticity, released included, changes as the kept vorticity's would with it."""
    dx, dy = displacement
    gamma, mx, my = ledger["circulation"], ledger["moment_x"], ledger["moment_y"]
    ledger["second_moment"] += 2 * (dx * mx + dy * my) + (dx * dx + dy * dy) * gamma
    ledger["moment_x"] = mx + dx * gamma
    ledger["moment_y"] = my + dy * gamma


def physical_moments(level, index_moments) -> dict:
    """Convert (sum w, sum w i, sum w j, sum w (i^2+j^2)) to physical moments."""
    m0, mi, mj, m2 = index_moments
    h = level.h
    x0, y0 = level.origin
    area = h * h
    gamma = m0 * area
    mx = (x0 * m0 + h * mi) * area
    my = (y0 * m0 + h * mj) * area
    second = ((x0 * x0 + y0 * y0) * m0 + 2 * h * (x0 * mi + y0 * mj) + h * h * m2) * area
    return {"circulation": gamma, "moment_x": mx, "moment_y": my, "second_moment": second}


@ti.kernel
def _flag_neighbours(pointer: ti.template(), flag: ti.template(), nbx: ti.i32, nby: ti.i32):
    for bi, bj in pointer:
        for a, b in ti.ndrange((-1, 2), (-1, 2)):
            ni = bi + a
            nj = bj + b
            if 0 <= ni < nbx and 0 <= nj < nby:
                flag[ni, nj] = 1


@ti.kernel
def _activate_flagged(mask: ti.template(), flag: ti.template(), b0: ti.i32, b1: ti.i32,
                      c0: ti.i32, c1: ti.i32, block: ti.template()):
    for bi, bj in ti.ndrange((b0, b1), (c0, c1)):
        if flag[bi, bj] == 1:
            # a store activates the block and its coarse parent (ti.activate on the
            # block pointer does not activate an inactive parent)
            mask[bi * block, bj * block] = 0
            flag[bi, bj] = 0


def dilate_support(level) -> None:
    """Activate the eight neighbour blocks of every active block."""
    bounds = active_node_bounds(level)
    if bounds is None:
        return
    s = level.storage
    _flag_neighbours(s.pointer, s.block_flag, *level.blocks)
    b = [x // level.block for x in bounds]
    _activate_flagged(s.mask, s.block_flag, max(b[0] - 1, 0),
                      min(b[2] + 1, level.blocks[0]), max(b[1] - 1, 0),
                      min(b[3] + 1, level.blocks[1]), level.block)


@ti.kernel
def _activate_all(mask: ti.template(), nbx: ti.i32, nby: ti.i32, block: ti.template()):
    for bi, bj in ti.ndrange(nbx, nby):
        mask[bi * block, bj * block] = 0     # a store activates the block and its parents


def activate_all_blocks(level) -> None:
    """Activate every block (periodic levels are dense)."""
    _activate_all(level.storage.mask, level.blocks[0], level.blocks[1], level.block)


@ti.kernel
def _mark(mask: ti.template()):
    for i, j in mask:
        mask[i, j] = 1


def mark_active_nodes(level) -> None:
    """Set the activity mask to 1 on every node of every active block."""
    _mark(level.storage.mask)


@ti.kernel
def _copy_active(source: ti.template(), target: ti.template()):
    for i, j in source:
        target[i, j] = source[i, j]


def copy_field(source, target) -> None:
    """target = source on the active nodes of source (activating target's blocks)."""
    _copy_active(source, target)


@ti.kernel
def _write_box(omega: ti.template(), values: ti.types.ndarray(), i0: ti.i32, j0: ti.i32,
               threshold: ti.f64):
    for a, b in ti.ndrange(values.shape[0], values.shape[1]):
        if ti.abs(values[a, b]) > threshold:
            omega[i0 + a, j0 + b] = values[a, b]


@ti.kernel
def _read_box(omega: ti.template(), values: ti.types.ndarray(), i0: ti.i32, j0: ti.i32):
    for i, j in omega:
        a = i - i0
        b = j - j0
        if 0 <= a < values.shape[0] and 0 <= b < values.shape[1]:
            values[a, b] = omega[i, j]


@ti.kernel
def _add_box(omega: ti.template(), values: ti.types.ndarray(), i0: ti.i32, j0: ti.i32):
    for a, b in ti.ndrange(values.shape[0], values.shape[1]):
        if values[a, b] != 0:
            omega[i0 + a, j0 + b] = omega[i0 + a, j0 + b] + values[a, b]   # no atomics


def add_dense(level, values: np.ndarray, i0: int, j0: int) -> None:
    """Add a dense array onto nodes [i0, i0+nx) x [j0, j0+ny) (only its nonzero entries,
    so that no block is activated for nothing)."""
    _add_box(level.omega, np.ascontiguousarray(values, dtype=np.float64), i0, j0)


def write_dense(level, values: np.ndarray, i0: int, j0: int, threshold: float = 0.0) -> None:
    """Write a dense array onto nodes [i0, i0+nx) x [j0, j0+ny) where |value| > threshold."""
    _write_box(level.omega, np.ascontiguousarray(values, dtype=np.float64), i0, j0,
               threshold)


def read_dense(level, i0: int, j0: int, nx: int, ny: int, field=None) -> np.ndarray:
    """The level's vorticity (or ``field``) on nodes [i0, i0+nx) x [j0, j0+ny), 0 where inactive."""
    out = np.zeros((nx, ny), dtype=np.float64)
    _read_box(level.omega if field is None else field, out, i0, j0)
    return out


@ti.kernel
def _replace_from_box(pointer: ti.template(), omega: ti.template(),
                      values: ti.types.ndarray(), i0: ti.i32, j0: ti.i32, b0: ti.i32,
                      b1: ti.i32, c0: ti.i32, c1: ti.i32, block: ti.template()):
    for bi, bj in ti.ndrange((b0, b1), (c0, c1)):
        held = False
        for a, b in ti.ndrange(block, block):
            x = _box_value(values, bi * block + a - i0, bj * block + b - j0)
            if x != 0 or not is_finite(x):
                held = True
        if held:
            for a, b in ti.ndrange(block, block):
                i = bi * block + a
                j = bj * block + b
                omega[i, j] = _box_value(values, i - i0, j - j0)
        elif ti.is_active(pointer, [bi, bj]):
            ti.deactivate(pointer, [bi, bj])


@ti.func
def _box_value(values: ti.template(), a, b):
    """values[a, b], or 0 outside the box."""
    x = 0.0 * values[0, 0]
    if 0 <= a < values.shape[0] and 0 <= b < values.shape[1]:
        x = values[a, b]
    return x


def replace_from_box(level, values, i0: int, j0: int) -> None:
    """Make a dense box of values (a NumPy array or a Taichi ndarray) on nodes
    [i0, i0+nx) x [j0, j0+ny) the level's vorticity, support included: the blocks the
    box touches that hold a nonzero (or non-finite) value become active and take the
    box's values (0 outside it), the others are freed. The box must cover the level's active blocks. Blocks active
    before and after keep their storage (their other node fields are rewritten at
    every step before they are read)."""
    block = level.block
    b0, c0 = max(i0 // block, 0), max(j0 // block, 0)
    b1 = min(-(-(i0 + values.shape[0]) // block), level.blocks[0])
    c1 = min(-(-(j0 + values.shape[1]) // block), level.blocks[1])
    _replace_from_box(level.storage.pointer, level.omega, values, i0, j0, b0, b1, c0, c1,
                      block)


@ti.kernel
def _write_blocks(omega: ti.template(), blocks: ti.types.ndarray(), values: ti.types.ndarray(),
                  i0: ti.i32, j0: ti.i32, block: ti.i32):
    for k, a, b in ti.ndrange(blocks.shape[0], block, block):
        i = blocks[k, 0] * block + a
        j = blocks[k, 1] * block + b
        omega[i, j] = values[i - i0, j - j0]


def active_blocks(level) -> np.ndarray:
    """(n, 2) indices of the level's active blocks, in lexicographic order."""
    found = active_block_map(level)
    if found is None:
        return np.zeros((0, 2), dtype=np.int32)
    b0, c0, flags = found
    return (np.argwhere(flags) + (b0, c0)).astype(np.int32)


def level_state(level) -> dict:
    """A level's geometry, active blocks and vorticity (on their bounding box) as plain
    numbers and arrays: what :func:`restore_level` needs to rebuild its support."""
    bounds = active_node_bounds(level) or (0, 0, 0, 0)
    return {"h": level.h, "origin": np.asarray(level.origin, dtype=float),
            "shape": np.asarray(level.shape, dtype=np.int64), "block": level.block,
            "box": np.asarray(bounds, dtype=np.int64), "blocks": active_blocks(level),
            "vorticity": read_dense(level, bounds[0], bounds[1], bounds[2] - bounds[0],
                                    bounds[3] - bounds[1])}


def restore_level(level, state: dict) -> None:
    """Replace a level's vorticity by the one :func:`level_state` gave (SceneError, a
    clause completing "checkpoint ... ", when it does not fit the level)."""
    geometry = (float(state["h"]), tuple(float(x) for x in state["origin"]),
                tuple(int(n) for n in state["shape"]), int(state["block"]))
    if geometry != (level.h, tuple(level.origin), tuple(level.shape), level.block):
        raise SceneError("its lattice (h, origin, shape, block) differs from the one its "
                         "scene builds.")
    blocks = np.ascontiguousarray(state["blocks"], dtype=np.int32)
    i0, j0, i1, j1 = (int(b) for b in state["box"])
    values = np.ascontiguousarray(state["vorticity"], dtype=np.float64)
    if blocks.ndim != 2 or blocks.shape[1] != 2 or values.shape != (i1 - i0, j1 - j0):
        raise SceneError("its block list and vorticity box have inconsistent shapes.")
    if len(blocks):
        low = blocks.min(axis=0) * level.block
        high = (blocks.max(axis=0) + 1) * level.block
        if (low < 0).any() or (high > np.asarray(level.shape)).any() \
                or (tuple(low), tuple(high)) != ((i0, j0), (i1, j1)):
            raise SceneError("its active blocks do not match its vorticity box.")
    level.storage.clear()
    if len(blocks):
        _write_blocks(level.omega, blocks, values, i0, j0, level.block)
