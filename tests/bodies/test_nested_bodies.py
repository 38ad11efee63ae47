"""A cylinder on nested levels: the region around the body stays on the finest level,
where it is penalized as on a uniform level (docs/bodies.md, "Nested levels")."""

import numpy as np
import pytest

from tests.bodies.runs import measure


@pytest.fixture(scope="module")
def nested():
    """The coarse cylinder to t = 1 on three nested levels of finest spacing D / 32 and
    on one uniform level of that spacing."""
    run = measure("nested")
    rows = run["nested"]
    run["first_coarse"] = next(n for n, r in enumerate(rows)
                               if r["particles_level_0"] + r["particles_level_1"] > 0)
    return run


def test_while_the_finest_level_holds_everything_it_is_the_uniform_run(nested):
    """Until a coarser level takes part of the wake (row 152 of 365, t = 0.40), the
    nested run is the uniform one: the same steps (their times to rounding) and drag to
    rounding (4e-13 measured)."""
    first = nested["first_coarse"]
    assert 0.25 < nested["nested"][first]["time"] < 0.9
    for u, n in zip(nested["uniform"][:first], nested["nested"][:first]):
        assert n["time"] == pytest.approx(u["time"], rel=1e-13)
        assert n["drag_coefficient"] == pytest.approx(u["drag_coefficient"], rel=1e-11)


def test_with_the_wake_shared_by_two_levels_the_drag_stays_the_uniform_one(nested):
    """Once level 1 holds part of the wake (256 particles at most), the drag stays
    within 1e-3 of the uniform run's (3.6e-4 measured; the drag is about 0.9-1.0)."""
    first = nested["first_coarse"]
    assert max(r["particles_level_1"] for r in nested["nested"]) >= 128
    drag = [(u["drag_coefficient"], n["drag_coefficient"])
            for u, n in zip(nested["uniform"][first:], nested["nested"][first:])]
    assert len(drag) > 100
    assert max(abs(u - n) for u, n in drag) < 1e-3


def test_only_the_finest_level_holds_vorticity_near_the_body(nested):
    """Within the penalization window and the refinement band (r < 0.906) the coarser
    levels hold nothing: the penalization on the finest level sees all of it (the
    ownership the split's taper gives; here the wall's detail alone would also keep
    the band refined after the first step, which the first test pins)."""
    *coarser, finest = nested["near_body"]
    assert coarser == [0.0] * len(coarser)
    assert finest > 1.0


def test_a_body_at_rest_on_nested_levels_makes_no_net_circulation(nested):
    last = nested["nested"][-1]
    total = last["circulation"] + last["released_circulation"]
    assert abs(total) < 1e-10 * nested["summed_circulation"]
    assert nested["summed_circulation"] > 1.0


def test_the_two_force_estimates_agree_on_nested_levels(nested):
    late = [r for r in nested["nested"] if r["time"] >= 0.25]     # T >= 0.5
    penalization = np.array([r["drag_coefficient"] for r in late])
    impulse = np.array([r["drag_coefficient_impulse"] for r in late])
    assert np.abs(impulse / penalization - 1).max() < 1e-2        # 2.9e-3 measured
    assert penalization.min() > 0.5


def test_a_towed_body_keeps_the_finest_level_with_it():
    """A cylinder towed 1.5 D through fluid at rest on three nested levels: the region
    kept on the finest level whatever the detail moves with it (every coarser block
    inside the body at the end is kept; none is when the region stays where it
    started), and the drag is the uniform run's of the same finest spacing (8e-12
    measured) while the coarser levels hold up to 256 particles of the wake left
    behind; no net circulation."""
    run = measure("towed_nested")
    assert run["kept_at_body"] == [True, True]
    uniform, nested = run["uniform"], run["nested"]
    assert len(uniform) == len(nested)
    assert max(r["particles_level_0"] + r["particles_level_1"] for r in nested) >= 128
    assert max(abs(u["drag_coefficient"] - n["drag_coefficient"])
               for u, n in zip(uniform, nested)) < 1e-9
    last = nested[-1]
    assert abs(last["drag_coefficient_impulse"] / last["drag_coefficient"] - 1) < 1e-2
    assert abs(last["circulation"] + last["released_circulation"]) < 1e-13
