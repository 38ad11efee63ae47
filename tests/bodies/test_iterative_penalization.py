"""The iterative penalization (``bodies.penalization_iterations``; Hejlesen,
Koumoutsakos, Leonard & Walther 2015).

A stream U past a cylinder with no vorticity yet, penalized once (run in a child
process, tests/bodies/runs.py): one penalization makes a vortex sheet on the wall,
and the velocity a vortex sheet induces jumps by its strength across it, half on
either side, so inside the body the divergence-free velocity keeps half the stream.
Each further iteration penalizes what is left.
"""

from .runs import measure


def test_one_penalization_leaves_half_the_stream_inside_and_each_iteration_halves_it():
    """Measured: r.m.s. 0.500 U inside after one penalization; the largest speed
    inside 0.516, 0.269, 0.143, 0.084 U after 1 to 4 (factors 0.52, 0.53, 0.59)."""
    rows = measure("penalization")["rows"]
    assert abs(rows[0]["rms"] - 0.5) <= 0.02, rows[0]
    for before, after in zip(rows, rows[1:]):
        assert after["max"] <= 0.65 * before["max"], (before, after)
    assert all(abs(r["force"][1]) <= 1e-12 * abs(r["force"][0]) for r in rows)
