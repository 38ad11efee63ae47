"""A quick built-in study writes its tables and figures and fits sensible orders."""

import csv
import math

import numpy as np
import pytest

from taichi_mr.cli import main
from taichi_mr.studies.builtin import STUDIES
from taichi_mr.studies.study import Method, Study, fitted_orders, history_error, run_study

from ..bodies.runs import measure

COLUMNS = {"study", "method", "h", "reference", "error_l2", "error_max", "wall_time",
           "steps", "peak_particles", "mean_particles", "particle_steps_per_second"}


def test_quick_perlman_study(tmp_path, capsys):
    """`taichi-mr study perlman --quick`: tables, figure, and orders within 0.5 of the
    schemes' (measured over h = 0.1, 0.05, 0.025: 2.49 for M'4, 4.30 for M'6, the
    coarse end pre-asymptotic; the full sweep to 0.0125 gives 2.27 and 3.81-4.02)."""
    study = STUDIES["perlman"]
    assert main(["study", "perlman", "--quick", "--quiet", "--out", str(tmp_path)]) == 0
    assert capsys.readouterr().out.count("rate = ") == len(study.methods)
    with open(tmp_path / "results.csv") as handle:
        table = list(csv.DictReader(handle))
    rows = [{**r, "h": float(r["h"]), "error_l2": float(r["error_l2"])} for r in table]
    orders = fitted_orders(study, rows)
    assert COLUMNS <= set(table[0])
    assert len(table) == len(study.methods) * len(study.quick_spacings)
    assert (tmp_path / "results.md").read_text().count("| mp4-rk2 |") == len(study.quick_spacings) + 1
    assert (tmp_path / "perlman.png").stat().st_size > 10_000
    for method in study.methods:
        order = orders[method.name]
        print(f"{method.name}: rate = {order:.2f} (expected {method.expected_order})")
        assert math.isfinite(order)
        assert abs(order - method.expected_order) <= 0.5


def test_study_errors_reproduce_exactly():
    study = STUDIES["perlman"]
    first = run_study(study, quick=True, progress=None)[:2]
    second = run_study(study, quick=True, progress=None)[:2]
    for a, b in zip(first, second):
        assert a["error_l2"] == b["error_l2"]      # the CPU scatters use no atomics


def test_a_method_with_its_own_ladder_runs_at_its_spacings():
    """The elliptical study's AMR curve sweeps level-0 spacings of its own."""
    perlman = STUDIES["perlman"]
    study = Study("ladders", "two ladders", perlman.scene,
                  [Method("study-ladder", {}, 2.0),
                   Method("own-ladder", {}, 2.0, quick_spacings=[0.2, 0.1])],
                  spacings=[0.1], quick_spacings=[0.1, 0.05])
    rows = run_study(study, quick=True, progress=None)
    assert [(r["method"], r["h"]) for r in rows] == [
        ("study-ladder", 0.1), ("study-ladder", 0.05), ("own-ladder", 0.2), ("own-ladder", 0.1)]
    amr = next(m for m in STUDIES["elliptical-vortex"].methods if m.name.startswith("amr"))
    assert amr.overrides["multiresolution.mode"] == "amr" and amr.ladder(study, False)[0] == 0.16


def test_the_history_error_is_taken_from_its_start_and_relative_to_the_reference():
    """A reference 1 + t against a run 1 + t + 0.1 t^2 on [0, 2], off by 1 more at
    t = 0 (an impulsive start's first instant): from t = 0.5 the largest difference
    is 0.4 (at t = 2) and the reference's largest value 3."""
    t = np.linspace(0.0, 2.0, 41)
    values = 1 + t + 0.1 * t**2
    values[0] += 1.0
    run, reference = list(zip(t, values)), list(zip(t[::2], 1 + t[::2]))
    assert history_error(run, reference) == pytest.approx(1.0)
    assert history_error(run, reference, start=0.5) == pytest.approx(0.4)
    assert history_error(run, reference, start=0.5, relative=True) == pytest.approx(0.4 / 3)
    shorter = reference[:11]            # to t = 1: compared over [0.5, 1] only
    assert history_error(run, shorter, start=0.5) == pytest.approx(0.1)
    assert math.isnan(history_error(run, reference, start=3.0))


def test_the_cylinder_study_converges_and_nested_levels_cost_no_drag():
    """The cylinder study's drag-history error on a short ladder (in a child process:
    :mod:`tests.bodies.runs` says why): it falls with the spacing at least at order
    0.74, the penalization's first order less a margin (0.73 to 0.33, order 1.12,
    measured), and three nested levels give the uniform level's error at the same
    finest spacing (to 0.13% measured)."""
    rows = measure("study")["rows"]
    errors = {(r["method"], r["h"]): r["error_drag_coefficient"] for r in rows}
    uniform = [errors["uniform", h] for h in (1 / 8, 1 / 16)]
    nested = [errors["nested-3-levels", h0] for h0 in (0.5, 0.25)]    # finest h0 / 4
    for coarse, fine in (uniform, nested):
        assert 0 < fine < 0.6 * coarse
    assert nested == pytest.approx(uniform, rel=0.02)
