"""Every numeric scene key at extreme values: a result or one sentence, never a warning.

A property test (hypothesis, derandomised so that every run draws the same 500
examples): one or two numeric keys of a small scene of some mode set to 0, +-1e-300,
+-1e300, NaN, +-inf or an ordinary value; the scene is loaded, built and stepped once
to its (short) end time in this process. Loading or building may refuse it with one
SceneError sentence; the step may refuse with one NumericalError sentence (a fixed
step above the Lagrangian CFL limit is only known once the velocity is); nothing may
print a Python warning (warnings are errors here) or raise anything else. The command
line turns the same refusals into one line and exit code 2 (a sample at the end).
"""

import math
import warnings

import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

import taichi_mr as tm
from taichi_mr.cli import main
from taichi_mr.errors import NumericalError, SceneError
from taichi_mr.scenes.schema import (BY_PATH, PROFILE_KEYS, PROFILE_KINDS, SCENE_KEYS, SELECTORS,
                                     VORTEX_KEYS, VORTEX_KINDS, failing)

# A small scene of each mode (the built-in scene and overrides), with its vortex kind.
BASES = {
    "uniform": ("perlman", {"discretization.h": 0.1, "time.end": 0.05}),
    "periodic": ("taylor-green", {"discretization.h": 2 * math.pi / 16, "time.end": 0.05}),
    "amr": ("elliptical-vortex-amr", {"discretization.h": 0.08, "multiresolution.levels": 2,
                                      "discretization.block": 8, "time.end": 0.02}),
    "mapped": ("lamb-oseen-mapped", {"discretization.h": 0.1, "time.end": 0.05}),
    "agm": ("elliptical-vortex-agm", {"discretization.h": 0.15, "time.end": 0.01,
                                      "velocity.solver": "direct",
                                      "multiresolution.agm.cells": 8}),
    "burgers": ("burgers-agm", {"time.end": 0.01}),
}
SPECIAL = [0.0, 1e-300, -1e-300, 1e300, -1e300, math.nan, math.inf, -math.inf]
ORDINARY = [0.5, 2.0, 3.0, -1.0]
INTEGERS = [0, -1, 1, 2, 3, 7, 64, 10**12, 10**400, 2.5]


def numeric_keys(base: str) -> list:
    """(dotted path, kind) of every numeric key a scene of ``base`` reads (a key it
    does not read is refused whatever its value)."""
    name, overrides = BASES[base]
    scene = tm.load_scene(name, overrides)
    selectors = {path: scene.get(path, BY_PATH[path].default) for path in SELECTORS}
    keys = [(k.path, k.kind) for k in SCENE_KEYS if k.kind in ("float", "int", "vector2")
            and failing(k, selectors) is None]
    if base == "burgers":
        kind = scene.data["initial"]["velocity"]["kind"]
        keys += [(f"initial.velocity.{n}", PROFILE_KEYS[n].kind) for n in PROFILE_KINDS[kind]]
    else:
        kind = scene.vortices[0]["kind"]
        keys += [(f"initial.vortex.0.{n}", VORTEX_KEYS[n].kind) for n in VORTEX_KINDS[kind]
                 if VORTEX_KEYS[n].kind in ("float", "vector2")]
    return keys


KEYS = {base: numeric_keys(base) for base in BASES}


def values(kind: str):
    number = st.sampled_from(SPECIAL + ORDINARY)
    if kind == "int":
        return st.sampled_from(INTEGERS + SPECIAL)
    if kind == "vector2":
        return st.lists(number, min_size=2, max_size=2)
    return number


@st.composite
def cases(draw):
    base = draw(st.sampled_from(sorted(BASES)))
    chosen = draw(st.lists(st.sampled_from(KEYS[base]), min_size=1, max_size=2,
                           unique_by=lambda key: key[0]))
    return base, {path: draw(values(kind)) for path, kind in chosen}


def one_sentence(err) -> bool:
    text = str(err)
    return "\n" not in text and text.endswith(".") and len(text) < 400


@settings(max_examples=500, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(cases())
def test_extreme_numbers_give_a_result_or_one_sentence(case):
    base, overrides = case
    name, small = BASES[base]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        try:
            scene = tm.load_scene(name, {**small, **overrides})
            sim = tm.Simulation(scene)
        except SceneError as err:
            assert one_sentence(err), str(err)
            event(f"{base}: refused at load or build")
            return
        with sim:
            try:
                sim.step(until=scene.get("time.end"))
                event(f"{base}: stepped")
            except NumericalError as err:
                assert one_sentence(err), str(err)
                event(f"{base}: step refused")


@pytest.mark.parametrize("setting", ["discretization.h=1e300", "discretization.h=1e-300",
                                     "initial.vortex.0.radius=nan",
                                     "initial.vortex.0.center=[1e300, 0]",
                                     "flow.viscosity=-inf", "time.end=1e13"])
def test_the_command_line_refuses_them_in_one_line(setting, capsys, tmp_path):
    code = main(["run", "perlman", "--set", "discretization.h=0.1", "--set", setting,
                 "--out", str(tmp_path / "run"), "--quiet"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and "\n" not in err and "Traceback" not in err, err


def test_a_spacing_larger_than_the_smallest_vortex_length_is_refused():
    with pytest.raises(SceneError, match=r"discretization.h = 0.31 is larger than the smallest "
                       r"length of initial.vortex\[0\] \(0.3, its core\)"):
        tm.load_scene("lamb-oseen", {"discretization.h": 0.31, "initial.vortex.0.core": 0.3})
    assert tm.load_scene("lamb-oseen", {"discretization.h": 0.3,
                                        "initial.vortex.0.core": 0.3}).get("discretization.h") == 0.3
    with pytest.raises(SceneError, match=r"its half wavelength pi / k"):
        tm.load_scene("taylor-green", {"discretization.h": 2 * math.pi / 3,
                                       "initial.vortex.0.wavenumber": 2.0})


def test_every_spacing_of_every_builtin_study_is_a_legal_scene():
    from taichi_mr.studies.builtin import STUDIES
    from taichi_mr.studies.study import method_scene
    for study in STUDIES.values():
        for method in study.methods:
            for quick in (False, True):
                for h in method.ladder(study, quick):
                    method_scene(study, method, h, None)    # SceneError if refused
