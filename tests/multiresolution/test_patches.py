"""Schwarz patches of a level: clusters of blocks, merged until disjoint."""

import numpy as np

from taichi_mr.multiresolution.patches import clusters, disjoint_boxes


def rounded(i0, j0, i1, j1):
    """Boxes of 16 k + 1 nodes, centred on the rectangle."""
    nx, ny = -(-(i1 - i0 - 1) // 16) * 16 + 1, -(-(j1 - j0 - 1) // 16) * 16 + 1
    return i0 - (nx - (i1 - i0)) // 2, j0 - (ny - (j1 - j0)) // 2, nx, ny


def test_blocks_far_apart_make_two_clusters_and_near_ones_one():
    flags = np.zeros((20, 4), dtype=bool)
    flags[0:2, 0:2] = flags[2, 3] = flags[18:20, 1] = True
    found = sorted(clusters((10, 5, flags), 8, reach=4, gap=20))
    assert found == [(76, 36, 108, 76), (220, 44, 244, 60)], found
    assert len(clusters((10, 5, flags), 8, reach=4, gap=200)) == 1
    assert clusters(None, 8, 4, 20) == []


def test_boxes_within_the_gap_are_merged_until_none_is():
    # a and b are 10 nodes apart once rounded, c far from both
    a, b, c = (0, 0, 17, 17), (26, 0, 43, 17), (200, 0, 217, 17)
    boxes = disjoint_boxes([a, b, c], gap=12, rounded=rounded)
    assert sorted(boxes) == [(-3, 0, 49, 17), (200, 0, 17, 17)], boxes
    assert sorted(disjoint_boxes([a, b, c], gap=8, rounded=rounded)) == \
        [(0, 0, 17, 17), (26, 0, 17, 17), (200, 0, 17, 17)]
    assert disjoint_boxes([a, b, c], gap=None, rounded=rounded) == [rounded(0, 0, 217, 17)]
    assert disjoint_boxes([], gap=12, rounded=rounded) == []
