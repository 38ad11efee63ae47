"""The steady wake's measures against fields and histories with known answers."""

import math

import numpy as np
import pytest

from taichi_mr.bodies.wake import drag_change, recirculation_length

RADIUS = 0.5
CLOSES = 2.23       # the closed wake's length behind the rear, in diameters


def closed_wake(points, stream=(1.0, 0.0), center=(0.3, -0.2)):
    """A flow along ``stream`` that runs backwards from the rear of a circle of
    RADIUS at ``center`` out to CLOSES diameters (a parabola in the distance d behind
    the rear, zero at the wall and at the wake's end), and forwards beyond."""
    direction = np.asarray(stream) / np.hypot(*stream)
    d = (points - center) @ direction - RADIUS
    along = d * (d - 2 * RADIUS * CLOSES) / 10
    return along[:, None] * direction


@pytest.mark.parametrize("stream", [(1.0, 0.0), (0.6, -0.8)])
def test_the_recirculation_length_is_where_the_backward_flow_ends(stream):
    length = recirculation_length(lambda p: closed_wake(p, stream), (0.3, -0.2), RADIUS,
                                  stream, spacing=0.03, reference_length=2 * RADIUS)
    # linear interpolation of a parabola between samples 0.0075 apart
    assert length == pytest.approx(CLOSES, abs=1e-4)


def test_a_wake_without_backward_flow_has_no_length_and_an_open_one_nan():
    def forward(points):
        return np.tile([1.0, 0.0], (len(points), 1))
    assert recirculation_length(forward, (0, 0), RADIUS, (1, 0), 0.03, 1.0) == 0.0
    assert math.isnan(recirculation_length(lambda p: -forward(p), (0, 0), RADIUS, (1, 0),
                                           0.03, 1.0, reach=5.0))


def test_the_drag_change_is_over_the_last_unit_of_time():
    t = np.linspace(0.0, 30.0, 3001)
    drag = 1.5 + 0.003 * t            # 0.003 per unit time, of 1.59 at the end
    assert drag_change(t, drag) == pytest.approx(0.003 / 1.59, rel=1e-9)
    assert math.isnan(drag_change(t[:50], drag[:50]))      # shorter than one unit
