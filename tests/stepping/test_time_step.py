"""The driver's choice of step and the bound it names (diagnostics column dt_limit)."""

import pytest

from taichi_mr import Simulation, load_scene

SMALL = {"discretization.h": 0.1}       # a lattice the suite builds anyway


def limits(overrides, given=None, end=0.1) -> list:
    """dt_limit after each step of the small Perlman patch run to ``end`` (after a first
    step of ``given`` length)."""
    with Simulation(load_scene("perlman", {**SMALL, **overrides})) as sim:
        assert sim.diagnostics()["dt_limit"] == ""         # no step yet
        out = []
        if given is not None:
            sim.step(dt=given)
            out.append(sim.diagnostics()["dt_limit"])
        while sim.time < end:
            sim.step(until=end)
            out.append(sim.diagnostics()["dt_limit"])
        return out


def test_a_fixed_step_is_named_and_the_last_is_shortened_to_end_on_time():
    # 0.03 three times, then the 0.01 left
    assert limits({"time.dt": 0.03}) == ["fixed", "fixed", "fixed", "end"]


@pytest.mark.parametrize("given", [None, 0.01])
def test_the_lagrangian_cfl_step_is_named_and_a_given_one_too(given):
    got = limits({}, given, end=3.0)        # CFL steps of about 0.5
    if given is not None:
        assert got.pop(0) == "given"
    assert got[-1] == "end" and len(got) > 2
    assert set(got[:-1]) == {"lagrangian_cfl"}
