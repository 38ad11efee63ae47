"""Reading a run folder's ``diagnostics.csv`` back, as columns of numbers (and words)."""

from __future__ import annotations

import csv

import numpy as np


#: The columns that hold words, not numbers.
WORDS = ("dt_limit",)


def read_diagnostics(path) -> dict:
    """The columns of a ``diagnostics.csv`` as float arrays, by header name (an empty
    cell, such as the energy of a row that does not compute it, reads as NaN), and
    those of :data:`WORDS` as arrays of strings."""
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    header, cells = rows[0], rows[1:]
    return {name: np.array([row[k] for row in cells]) if name in WORDS else
            np.array([float(row[k]) if row[k] else np.nan for row in cells])
            for k, name in enumerate(header)}
