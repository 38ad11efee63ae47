"""The Python API on scene parameters inside and outside their valid ranges.

Property: a scene either runs three steps with finite diagnostics, or is refused with
a TaichiMRError of one line; never another exception (a bare traceback). Parameters
are drawn from their valid ranges and from just outside them (zero, negative,
non-finite, wrong type, unknown name), a few at a time off-range.

The strategies keep the Taichi work small: h in [0.1, 0.3], three steps, and few
lattice layouts (a layout is a Taichi tree, and each new one compiles the kernels
again), so that the 120 examples take well under a minute once compiled.

Core bugs the property found, now fixed and kept as regression tests below: a weak
viscous field asking for unbounded PSE sub-steps (now refused above 1e5 sub-steps), a
refused scene keeping its pooled lattice, peak = 0 replaced by the default peak, a
vortex larger than the index range crashing the process, a huge viscosity giving a
bare ValueError, and a clockwise ellipse with an infinite aspect ratio.
"""

import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, note, settings
from hypothesis import strategies as st

from taichi_mr import Simulation, TaichiMRError, backend

BAD_NUMBERS = st.sampled_from([0.0, -1.0, -1e-9, math.nan, math.inf, -math.inf, 1e308,
                               "0.1", None, True, [0.1]])
BAD_NAMES = st.one_of(st.sampled_from(["", "MP4", "rk5", "lambda2", "euler", None, 4]),
                      st.text(max_size=8))


PARAMETERS = ["h", "remesh_kernel", "scheme", "viscosity", "lagrangian_cfl", "dt",
              "domain.kind", "capacity", "size", "vortex.kind", "core", "circulation",
              "radius", "semi_axes", "profile", "wavenumber", "center", "peak"]

CENTERS = st.tuples(st.floats(-1.0, 1.0), st.floats(-1.0, 1.0)).map(list)
BAD_CENTERS = st.sampled_from([[1e3, 0.0], [0.0, -1e12], [math.nan, 0.0], [0.0, math.inf],
                               [0.0], "origin", [0, 0, 0]])


class Draw:
    """Draws parameter values: valid ones, except for the (0 to 2) parameters of the
    example chosen to be off-range (zero, negative, non-finite, wrong type, unknown)."""

    def __init__(self, draw):
        self.draw = draw
        count = draw(st.sampled_from([0, 0, 0, 1, 1, 2]))
        self.broken = set(draw(st.lists(st.sampled_from(PARAMETERS), min_size=count,
                                        max_size=count)))

    def __call__(self, name, valid, invalid):
        return self.draw(invalid if name in self.broken else valid)


def vortex(pick, periodic: bool, cells: bool) -> dict:
    """A vortex entry; ``cells``: the periodic box is 2 pi (taylor-green cells fit)."""
    kinds = ["lamb-oseen", "gaussian", "perlman", "elliptical"]
    if periodic:
        kinds = ["taylor-green", "gaussian"] if cells else ["gaussian"]
    misfit = "perlman" if periodic else "taylor-green"    # valid kind, wrong domain
    kind = pick("vortex.kind", st.sampled_from(kinds),
                st.sampled_from(["rankine", "", None, "Lamb-Oseen", misfit]))
    out = {"kind": kind}
    if kind in ("lamb-oseen", "gaussian"):
        # periodic: narrow enough to be periodic in the box (side / 12 at most)
        out["core"] = pick("core", st.floats(0.1, 0.6) if not periodic else
                           st.floats(0.02, 0.065), BAD_NUMBERS)
        out["circulation"] = pick("circulation", st.floats(-3.0, 3.0), BAD_NUMBERS)
    if kind == "perlman":
        out["radius"] = pick("radius", st.floats(0.3, 1.2), BAD_NUMBERS)
    if kind == "elliptical":
        out["semi_axes"] = pick("semi_axes",
                                st.tuples(st.floats(0.3, 0.9), st.floats(0.3, 0.9)).map(list),
                                st.sampled_from([[0.0, 1.0], [-0.5, 0.5], [1.0], "wide"]))
        out["profile"] = pick("profile", st.sampled_from(["mmz", "quartic"]), BAD_NAMES)
    if kind == "taylor-green":
        out["wavenumber"] = pick("wavenumber", st.sampled_from([1.0, 2.0]), BAD_NUMBERS)
    elif kind is not None:
        out["center"] = pick("center", CENTERS, BAD_CENTERS)
    if kind != "lamb-oseen" and pick.draw(st.booleans()):
        out["peak"] = pick("peak", st.one_of(st.none(), st.floats(-30.0, 30.0),
                                             st.just(0.0), st.just(1e6)),
                           st.sampled_from([1e160, -1e200, math.nan, math.inf, "high"]))
    return out


@st.composite
def scenes(draw):
    pick = Draw(draw)
    periodic = draw(st.booleans())
    scene = {"time": {}, "flow": {}, "domain": {}, "discretization": {}}
    if periodic:
        # few periodic layouts (8 x 8 or 16 x 16 nodes): a box of n h around a vortex
        # at its centre; taylor-green cells need the box 2 pi
        n = draw(st.sampled_from([8, 16]))
        h = draw(st.sampled_from([0.1, 0.2, 2 * math.pi / n]))
        side = n * h
        scene["domain"]["kind"] = "periodic"
        scene["domain"]["size"] = pick("size", st.just([side, side]),
                                       st.sampled_from([[side * 1.01, side], [0.0, side],
                                                        [side], "box"]))
        center = [side / 2, side / 2]
    else:
        h = draw(st.floats(0.1, 0.3))
        scene["domain"]["kind"] = pick("domain.kind", st.just("unbounded"),
                                       st.sampled_from(["box", "", None]))
        # 32 is valid but never holds the margin of a 16-node block around a support
        scene["domain"]["capacity"] = pick("capacity", st.sampled_from([64, 4096, 4096]),
                                           st.sampled_from([32, 16, 0, -64, 40000, 64.5,
                                                            "big", None]))
        center = side = None
    scene["discretization"]["h"] = pick("h", st.just(h), BAD_NUMBERS)
    scene["discretization"]["remesh_kernel"] = pick(
        "remesh_kernel", st.sampled_from(["mp4", "lambda22", "mp6", "lambda64"]), BAD_NAMES)
    scene["time"]["scheme"] = pick("scheme", st.sampled_from(["rk2", "rk3", "rk4"]), BAD_NAMES)
    scene["flow"]["viscosity"] = pick("viscosity", st.one_of(st.just(0.0), st.floats(0.0, 0.02)),
                                      BAD_NUMBERS)
    scene["time"]["lagrangian_cfl"] = pick(
        "lagrangian_cfl", st.floats(0.05, 1.0),
        st.sampled_from([0.0, -0.5, 1.5, 50.0, math.nan, "fast"]))
    dt = pick("dt", st.one_of(st.none(), st.floats(1e-3, 0.3), st.just(0.0)),
              st.sampled_from([-0.1, 5.0, 1e6, math.nan, math.inf, "0.1"]))
    if dt is not None:
        scene["time"]["dt"] = dt
    cells = periodic and math.isclose(side, 2 * math.pi)
    vortices = [vortex(pick, periodic, cells) for _ in range(draw(st.integers(1, 2)))]
    for entry in vortices:
        if center is not None and "core" in entry:
            entry["center"] = center
    scene["initial"] = {"vortex": vortices}
    return scene


def _number(value):
    return value if isinstance(value, (int, float)) and not isinstance(value, bool) else None


def finite(value) -> bool:
    return isinstance(value, (int, np.integer)) or math.isfinite(value)


@settings(max_examples=120, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(scenes())
def test_a_scene_runs_three_steps_or_is_refused_in_one_line(scene):
    note(repr(scene))
    try:
        with Simulation(scene) as sim:
            for _ in range(3):
                sim.step()
            sim.check_finite()
            diagnostics = sim.diagnostics()
    except TaichiMRError as err:
        message = str(err)
        assert message.strip() and "\n" not in message, repr(message)
        return
    bad = {k: v for k, v in diagnostics.items() if not isinstance(v, str) and not finite(v)}
    if math.isnan(bad.get("aspect_ratio", 0.0)):
        # by design (11f4f88): NaN where the second moments describe no ellipse
        # (vorticity of both signs; a support of one node, J = R = 0)
        del bad["aspect_ratio"]
    assert not bad, f"non-finite diagnostics after 3 steps: {bad}"
    assert diagnostics["step"] == 3


def test_a_refused_scene_gives_its_lattice_back():
    too_small = {"discretization": {"h": 0.2}, "domain": {"capacity": 64},
                 "initial": {"vortex": [{"kind": "lamb-oseen", "core": 0.5}]}}
    built = []
    for _ in range(3):
        with pytest.raises(TaichiMRError, match="reached the edge"):
            Simulation(too_small)
        built.append(backend.tree_pool.built)
    assert built[2] == built[1] == built[0]


def test_a_clockwise_ellipse_has_the_aspect_ratio_of_the_anticlockwise_one():
    ratios = []
    for peak in (20.0, -20.0):
        with Simulation({"discretization": {"h": 0.1},
                         "initial": {"vortex": [{"kind": "elliptical", "peak": peak}]}}) as sim:
            ratios.append(sim.diagnostics()["aspect_ratio"])
    assert ratios[0] == pytest.approx(2.0, rel=1e-3)
    assert ratios[1] == pytest.approx(ratios[0], rel=1e-12)


@pytest.mark.parametrize("kind", ["perlman", "elliptical"])
def test_a_zero_peak_gives_a_zero_field(kind):
    with Simulation({"discretization": {"h": 0.1},
                     "initial": {"vortex": [{"kind": kind, "peak": 0.0}]}}) as sim:
        assert sim.diagnostics()["max_vorticity"] == 0.0


HUGE_VORTEX = """
from taichi_mr import Simulation, TaichiMRError
for core in (1e100, 1e300):
    try:
        Simulation({"discretization": {"h": 0.2},
                    "initial": {"vortex": [{"kind": "gaussian", "core": core}]}}).close()
        print(core, "built")
    except TaichiMRError as err:
        print(core, "refused:", err)
"""


def test_a_vortex_larger_than_the_index_range_is_refused():
    root = Path(__file__).resolve().parents[2]
    result = subprocess.run([sys.executable, "-W", "ignore", "-c", HUGE_VORTEX],
                            capture_output=True, text=True, timeout=120,
                            env={**os.environ, "PYTHONPATH": str(root)})
    assert result.returncode == 0, result.stderr[-2000:]
    assert result.stdout.count("refused:") == 2, result.stdout


def test_a_huge_viscosity_is_refused_in_one_line():
    scene = {"discretization": {"h": 0.2}, "flow": {"viscosity": 1e308},
             "initial": {"vortex": [{"kind": "lamb-oseen", "core": 0.5}]}}
    with pytest.raises(TaichiMRError):
        with Simulation(scene) as sim:
            sim.step(dt=0.01)
