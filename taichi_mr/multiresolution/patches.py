"""The Schwarz patches of a level: disjoint rectangles around clusters of what it holds.

A level of the hierarchy may hold vorticity in several places (two vortices far
apart). Its Schwarz patches (:func:`~taichi_mr.velocity.schwarz.solve_nested`) are then
one rectangle per cluster instead of one bounding rectangle: the active blocks are
grouped into connected clusters (blocks nearer than the clusters' spacing belong to one),
each cluster's rectangle is grown by the particles' reach and joined by the regions the
finer patches need (:func:`clusters`), and rectangles whose rounded boxes overlap or come
within ``gap`` nodes of each other are merged (:func:`disjoint_boxes`), so the patches of
one level are disjoint and apart by more than ``gap``.

Rectangles are half open, (i0, j0, i1, j1), in the level's node units; boxes are
(i0, j0, nx, ny) of nodes.
"""

from __future__ import annotations

from typing import Callable

import numpy as np
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components


def clusters(blocks, block: int, reach: int, gap: int) -> list:
    """Rectangles around the connected clusters of active blocks, grown by ``reach``:
    ``blocks`` is (b0, c0, flags) as :func:`~taichi_mr.lattice.support.active_block_map`
    gives it (or None); blocks whose grown rectangles come within about ``gap`` nodes
    of each other share a cluster (the merge of :func:`disjoint_boxes` joins the rest)."""
    if blocks is None:
        return []
    b0, c0, flags = blocks
    spread = -(-(2 * reach + gap) // (2 * block))
    joined = ndimage.binary_dilation(flags, np.ones((3, 3), dtype=bool), iterations=spread) \
        if spread else flags
    labels, _ = ndimage.label(joined, np.ones((3, 3), dtype=bool))
    out = []
    for rows, cols in ndimage.find_objects(np.where(flags, labels, 0)):
        if rows is None:
            continue
        out.append(((b0 + rows.start) * block - reach, (c0 + cols.start) * block - reach,
                    (b0 + rows.stop) * block + reach, (c0 + cols.stop) * block + reach))
    return out


def _separation(a, b) -> int:
    """Spacings between the nearest nodes of boxes a and b (Chebyshev; < 0: overlap)."""
    return max(b[0] - (a[0] + a[2] - 1), a[0] - (b[0] + b[2] - 1),
               b[1] - (a[1] + a[3] - 1), a[1] - (b[1] + b[3] - 1))


def _union(rectangles) -> tuple:
    r = np.asarray(rectangles)
    return (int(r[:, 0].min()), int(r[:, 1].min()), int(r[:, 2].max()), int(r[:, 3].max()))


def disjoint_boxes(rectangles, gap: int | None, rounded: Callable) -> list:
    """Boxes ``rounded(i0, j0, i1, j1)`` holding the ``rectangles``, one per group of
    rectangles whose boxes overlap or come within ``gap`` nodes of each other (merged
    until none do; ``gap`` None: one box for all)."""
    rects = [tuple(int(v) for v in r) for r in rectangles]
    if not rects:
        return []
    if gap is None:
        return [rounded(*_union(rects))]
    while True:
        boxes = [rounded(*r) for r in rects]
        near = [(a, b) for a in range(len(boxes)) for b in range(a + 1, len(boxes))
                if _separation(boxes[a], boxes[b]) <= gap]
        if not near:
            return boxes
        rows, cols = np.array(near).T
        graph = coo_matrix((np.ones(len(near)), (rows, cols)), shape=(len(rects),) * 2)
        count, group = connected_components(graph, directed=False)
        rects = [_union([r for r, g in zip(rects, group) if g == k]) for k in range(count)]
