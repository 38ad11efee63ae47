"""Statistics of periodic vortex shedding from a body's force history.

A lift period runs from one upward zero crossing of the lift to the next (crossings
located by linear interpolation between samples). Shedding is periodic once the
largest lift of successive periods differs by less than a relative ``tolerance``
(0.5% by default) from some period on to the end of the history: per period, not per
local maximum, since a coarse wake's lift may have two maxima a period. The window of
the statistics runs over whole periods, from the start of that period to the last
crossing, and holds at least ``periods`` of them. Over it:

- the Strouhal number St = f L / U, f the periods counted over the window's length
  (whole periods between crossings, not a bin of a spectrum);
- the mean drag coefficient and the r.m.s. lift coefficient, time averages by the
  trapezoidal rule (the samples need not be equally spaced).
"""

from __future__ import annotations

import numpy as np


def shedding_statistics(time, drag, lift, reference_length: float,
                        reference_speed: float, tolerance: float = 0.005,
                        periods: int = 10) -> dict | None:
    """``strouhal_number``, ``mean_drag_coefficient``, ``rms_lift_coefficient``, the
    ``periods`` counted and the window (``window_start``, ``window_end``) of a
    periodic history, or None while the shedding is not periodic over ``periods``
    periods (see the module docstring)."""
    time, drag, lift = (np.asarray(a, dtype=float) for a in (time, drag, lift))
    keep = np.isfinite(time) & np.isfinite(drag) & np.isfinite(lift)
    time, drag, lift = time[keep], drag[keep], lift[keep]
    crossings = upward_crossings(time, lift)
    first = periodic_start(time, lift, crossings, tolerance)
    if first is None:
        return None
    crossings = crossings[first:]
    if len(crossings) < periods + 1:
        return None
    t0, t1 = crossings[0], crossings[-1]
    count = len(crossings) - 1
    return {"strouhal_number": count / (t1 - t0) * reference_length / reference_speed,
            "mean_drag_coefficient": time_average(time, drag, t0, t1),
            "rms_lift_coefficient": float(np.sqrt(time_average(time, lift**2, t0, t1))),
            "periods": count, "window_start": float(t0), "window_end": float(t1)}


def periodic_start(time, lift, crossings, tolerance: float) -> int | None:
    """The index among the upward ``crossings`` of the lift of the first period from
    which on the largest lift of successive periods differs by less than
    ``tolerance`` of itself; None without two such periods."""
    if len(crossings) < 3:
        return None
    peaks = np.array([lift[(time > a) & (time < b)].max(initial=-np.inf)
                      for a, b in zip(crossings[:-1], crossings[1:])])
    steady = np.abs(np.diff(peaks)) < tolerance * np.abs(peaks[:-1])
    if not steady[-1]:
        return None
    return int(len(steady) - np.argmin(steady[::-1])) if not steady.all() else 0


def upward_crossings(time, values) -> np.ndarray:
    """Times where ``values`` crosses zero upwards, by linear interpolation."""
    k = np.nonzero((values[:-1] < 0) & (values[1:] >= 0))[0]
    fraction = -values[k] / (values[k + 1] - values[k])
    return time[k] + fraction * (time[k + 1] - time[k])


def time_average(time, values, t0: float, t1: float) -> float:
    """The time average of ``values`` over [t0, t1] (trapezoidal, the ends
    interpolated)."""
    inside = (time > t0) & (time < t1)
    t = np.concatenate([[t0], time[inside], [t1]])
    v = np.concatenate([[np.interp(t0, time, values)], values[inside],
                        [np.interp(t1, time, values)]])
    return float(np.trapezoid(v, t) / (t1 - t0))
