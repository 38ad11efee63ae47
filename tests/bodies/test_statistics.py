"""Shedding statistics against synthetic force histories with known answers."""

import numpy as np
import pytest

from taichi_mr.bodies.statistics import shedding_statistics

FREQUENCY = 0.165       # the Strouhal number of the cylinder at Re = 100 (D = U = 1)


def history(end=200.0, samples=40001, growth_until=100.0):
    """A lift that grows until ``growth_until`` and then oscillates at FREQUENCY with
    amplitude 0.325 (r.m.s. 0.2298), the drag 1.34 plus an oscillation at twice the
    frequency, on unequal time steps."""
    s = np.linspace(0, 1, samples)
    t = end * (s + 0.02 * np.sin(2 * np.pi * 7 * s) / (2 * np.pi * 7))
    amplitude = 0.325 * np.minimum(1.0, np.exp((t - growth_until) / 5))
    lift = amplitude * np.sin(2 * np.pi * FREQUENCY * t + 0.4)
    drag = 1.34 + 0.02 * np.sin(4 * np.pi * FREQUENCY * t + 1.1)
    return t, drag, lift


def test_a_periodic_history_gives_its_frequency_mean_drag_and_rms_lift():
    t, drag, lift = history()
    got = shedding_statistics(t, drag, lift, 1.0, 1.0)
    assert got["strouhal_number"] == pytest.approx(FREQUENCY, rel=1e-6)
    assert got["mean_drag_coefficient"] == pytest.approx(1.34, rel=1e-7)
    assert got["rms_lift_coefficient"] == pytest.approx(0.325 / np.sqrt(2), rel=1e-6)
    # the window starts at the first upward crossing after the first maximum that no
    # longer grows (after t = 100: within two periods) and holds whole periods only
    assert 100 <= got["window_start"] <= 100 + 2 / FREQUENCY
    periods = (got["window_end"] - got["window_start"]) * FREQUENCY
    assert periods == pytest.approx(round(periods), abs=1e-4) and got["periods"] >= 10


def test_reference_length_and_speed_scale_the_strouhal_number():
    t, drag, lift = history()
    got = shedding_statistics(t, drag, lift, 2.0, 0.5)
    assert got["strouhal_number"] == pytest.approx(4 * FREQUENCY, rel=1e-6)


@pytest.mark.parametrize("case", ["growing", "short", "steady"])
def test_no_statistics_before_the_shedding_is_periodic(case):
    if case == "growing":       # still growing at the end
        t, drag, lift = history(growth_until=250.0)
    elif case == "short":       # periodic for fewer than ten periods
        t, drag, lift = history(growth_until=150.0)
    else:                       # no shedding at all: a steady wake
        t, drag, lift = history()
        lift = np.zeros_like(lift)
    assert shedding_statistics(t, drag, lift, 1.0, 1.0) is None


def test_a_lift_with_two_maxima_a_period_is_periodic_by_its_periods():
    """A coarse wake's lift can peak twice a period, the two maxima 10% apart: the
    periods' largest lift, not successive maxima, says it is periodic."""
    t, drag, lift = history()
    phase = 2 * np.pi * FREQUENCY * t + 0.4
    amplitude = 0.325 * np.minimum(1.0, np.exp((t - 100.0) / 5))   # history()'s
    lift = amplitude * (np.sin(phase) + 0.3 * np.sin(3 * phase) + 0.05 * np.sin(2 * phase))
    got = shedding_statistics(t, drag, lift, 1.0, 1.0)
    assert got["strouhal_number"] == pytest.approx(FREQUENCY, rel=1e-6)
    # orthogonal harmonics: r.m.s. = 0.325 sqrt((1 + 0.3^2 + 0.05^2) / 2)
    assert got["rms_lift_coefficient"] == pytest.approx(
        0.325 * np.sqrt((1 + 0.09 + 0.0025) / 2), rel=1e-5)
