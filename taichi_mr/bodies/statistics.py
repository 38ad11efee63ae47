"""Statistics of periodic vortex shedding from a body's force history.

Shedding is periodic once successive maxima of the lift differ by less than a relative
``tolerance`` (0.5% by default) from some maximum on to the end of the history. The
window of the statistics runs over whole lift periods: from the first upward zero
crossing of the lift after that maximum to the last one (crossings located by linear
interpolation between samples), and holds at least ``periods`` of them. Over it:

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
    start = periodic_start(time, lift, tolerance)
    if start is None:
        return None
    crossings = upward_crossings(time, lift)
    crossings = crossings[crossings >= start]
    if len(crossings) < periods + 1:
        return None
    t0, t1 = crossings[0], crossings[-1]
    count = len(crossings) - 1
    return {"strouhal_number": count / (t1 - t0) * reference_length / reference_speed,
            "mean_drag_coefficient": time_average(time, drag, t0, t1),
            "rms_lift_coefficient": float(np.sqrt(time_average(time, lift**2, t0, t1))),
            "periods": count, "window_start": float(t0), "window_end": float(t1)}


def periodic_start(time, lift, tolerance: float) -> float | None:
    """The time of the first lift maximum from which on successive maxima differ by
    less than ``tolerance`` of themselves; None without two such maxima."""
    peak = (lift[1:-1] > lift[:-2]) & (lift[1:-1] >= lift[2:]) & (lift[1:-1] > 0)
    index = np.nonzero(peak)[0] + 1
    if len(index) < 2:
        return None
    values = lift[index]
    steady = np.abs(np.diff(values)) < tolerance * np.abs(values[:-1])
    if not steady[-1]:
        return None
    first = len(steady) - np.argmin(steady[::-1]) if not steady.all() else 0
    return float(time[index[first]])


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
