"""The elliptical vortex benchmark (demos/elliptical_vortex) at low resolution.

Runs the benchmark's runner on two coarse cases to t = 1.5 with the command line, and
its report on the run folders: the aspect ratio follows an independent code's (the
pseudo-spectral fluidsim ns2d at 512^2 in a 4 pi periodic box: lambda = 1.776 at
t = 0.5 and 1.317 at t = 1.0, docs/benchmarks/elliptical-vortex.md; its periodic images
and removed mean vorticity make it close, not exact) while circulation and linear
impulse are kept to round-off. About 20 s on 2 idle cores.
"""

import math
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "demos" / "elliptical_vortex"))

import cases  # noqa: E402
import report  # noqa: E402
import run  # noqa: E402

from taichi_mr.diagnostics import effective_reynolds_number, local_maximum  # noqa: E402
from taichi_mr.io.diagnostics_file import read_diagnostics  # noqa: E402


@pytest.fixture(scope="module")
def coarse_runs(tmp_path_factory):
    """Two coarse runs to t = 1.5 (M'6 tensor-product remeshing at CFL 0.25, the
    settings of the benchmark's tables with a larger step to keep them short), the
    finer one the reference of the pair."""
    root = tmp_path_factory.mktemp("elliptical")
    made = []
    for h, reference in ((0.08, False), (0.04, True)):
        case = cases.Case(f"test-h{h:g}", "uniform", "elliptical-vortex",
                          {"discretization.h": h, "discretization.remesh_kernel": "mp6",
                           "discretization.remesh_scheme": "tensor",
                           "time.lagrangian_cfl": 0.25}, end=cases.SPLIT_TIME,
                          reference=reference)
        made.append(report.load_run(run.run_case(case, root)))
    return made


def test_benchmark_axisymmetrises_and_conserves(coarse_runs):
    metrics = [report.run_metrics(r) for r in coarse_runs]
    report.add_errors(coarse_runs, metrics)
    coarse, fine = metrics
    assert fine["end"] == pytest.approx(1.5)
    # measured 1.7837 and 1.3368 at h = 0.04 and at h = 0.02: converged in h, 0.4% and
    # 1.5% from the periodic reference; the effect (lambda from 2.0) is 0.22 and 0.66
    history = coarse_runs[1]["diagnostics"]
    for t, reference, tolerance in ((0.5, 1.776, 0.015), (1.0, 1.317, 0.03)):
        got = np.interp(t, history["time"], history["aspect_ratio"])
        assert abs(got - reference) < tolerance, (t, got)
    assert 1.0 < fine["lambda_1.5"] < 1.1          # published about 1.1 (Koumoutsakos 1997)
    assert fine["circulation_change"] < 1e-12
    assert fine["impulse_change"] < 1e-12
    assert fine["max_vorticity_change"] < 0.025      # 1.4% at h = 0.04: the peak smears
    assert 0 < fine["enstrophy_loss"] < 0.02
    # the time step's numerical viscosity at Lagrangian CFL 0.25: Re_eff = 5.8e4 at
    # h = 0.08, 0.04 and 0.02 alike (the published 1e8 needs CFL 0.035)
    assert fine["re_eff_end"] > 5e4
    # the coarse run is compared with the reference and is further from it than zero
    assert fine["reference"] == "" and coarse["reference"] == "test-h0.04"
    # measured 0.097 (relative L2 at t = 1.5); h = 0.04 against h = 0.02 gives 0.046
    assert 0.05 < coarse["error_l2_1.5"] < 0.15
    tables = report.markdown_tables(metrics)
    assert "### uniform" in tables and "test-h0.08" in tables
    # the runner records the load during each leg; the report reads spacing and levels
    assert all("load_samples" in leg for leg in coarse_runs[1]["record"]["legs"])
    assert fine["load_max"] >= fine["load_mean"] >= 0
    assert fine["levels"] == 1 and fine["h"] == 0.04 and fine["kernel"] == "mp6"


def test_runner_skips_a_finished_run(coarse_runs, capsys):
    folder = coarse_runs[0]["folder"]
    case = cases.Case("test-h0.08", "uniform", "elliptical-vortex", end=cases.SPLIT_TIME)
    assert run.run_case(case, folder.parent) == folder
    assert "done already" in capsys.readouterr().out


def test_error_against_is_zero_for_the_reference_itself_and_refuses_odd_spacings():
    points = np.array([[0.0, 0.0], [0.1, 0.0], [0.0, 0.1], [0.2, 0.2]])
    snapshot = (1.5, points, np.array([3.0, 1.0, 2.0, 0.5]))
    same = report.error_against(snapshot, 0.1, snapshot, 0.1)
    assert same == {"error_l2": 0.0, "error_max": 0.0}
    coarse = (1.5, points[[0, 3]], np.array([3.0, 0.0]))
    errors = report.error_against(coarse, 0.2, snapshot, 0.1)
    assert errors["error_max"] == pytest.approx(0.5 / 3.0)
    with pytest.raises(ValueError):
        report.error_against(snapshot, 0.15, snapshot, 0.1)


def test_local_maximum_and_effective_reynolds_number():
    t = np.linspace(0, 8, 801)
    lam = 1.2 + 0.1 * np.sin(t)           # maxima at pi/2 and 5 pi/2
    assert local_maximum(t, lam, 0.0, 2.0)[0] == pytest.approx(math.pi / 2, abs=0.01)
    assert local_maximum(t, lam, 3.0, 4.5) is None
    assert effective_reynolds_number(-20.0, 2e-6) == pytest.approx(1e7)
    assert effective_reynolds_number(20.0, 0.0) == math.inf


def test_cases_select_by_name_and_method():
    assert {c.name for c in cases.cases_of(["uniform"])} == {
        c.name for c in cases.CASES if c.method == "uniform" and c.in_default_set}
    assert [c.end for c in cases.cases_of(["uniform-mp6-h0.01-t24"])] == [24.0]
    assert next(c for c in cases.CASES if c.reference and c.profile == "mmz")
    with pytest.raises(SystemExit):
        cases.cases_of(["no-such-case"])


@pytest.mark.slow
def test_the_scene_defaults_meet_koumoutsakos_targets_to_t8(tmp_path):
    """``taichi-mr run elliptical-vortex --set time.end=8 --set discretization.h=0.005``
    with the scene's defaults meets every target of Koumoutsakos 1997 (3-4.5 minutes
    on 2 idle cores; docs/benchmarks/elliptical-vortex.md, "The scene's defaults")."""
    from taichi_mr.cli import main

    out = tmp_path / "run"
    assert main(["run", "elliptical-vortex", "--set", "time.end=8", "--set",
                 "discretization.h=0.005", "--out", str(out), "--quiet"]) == 0
    d = read_diagnostics(out / "diagnostics.csv")
    t, lam = d["time"], d["aspect_ratio"]
    assert t[-1] == pytest.approx(8.0)
    assert 1.0 <= np.interp(1.5, t, lam) <= 1.25
    bump = local_maximum(t, lam, 3.0, 4.5)
    assert bump is not None and 1.25 <= bump[1] <= 1.45
    assert np.interp(7.0, t, lam) <= 1.1
    assert np.abs(d["max_vorticity"] / d["max_vorticity"][0] - 1).max() < 2.5e-3
    assert 0 < 1 - d["enstrophy"][-1] / d["enstrophy"][0] < 0.02
    assert np.abs(d["circulation"] / d["circulation"][0] - 1).max() < 1e-12
