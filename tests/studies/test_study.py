"""A quick built-in study writes its tables and figures and fits sensible orders."""

import csv
import math

from taichi_mr.cli import main
from taichi_mr.studies.builtin import STUDIES
from taichi_mr.studies.study import Method, Study, fitted_orders, run_study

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
