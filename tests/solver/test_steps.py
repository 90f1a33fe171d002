"""Load-step control without dolfinx: sizes, clamping, cuts, growth, retries."""
import pytest

from fenics_fiber.solver.steps import StepControl
from fenics_fiber.typed_scene import default_section

OPTS = {"steps": 10, "max_step": 0.25, "min_step": 1e-3, "grow": 1.5, "cut": 0.5,
        "fast_iterations": 6}


def control(start=0.0, end=1.0, **kw):
    return StepControl.from_options(default_section("solver", **(OPTS | kw)), start, end)


def test_first_step_and_clamping_in_both_directions():
    c = control(0.2, 0.6)
    assert c.total == pytest.approx(0.4) and c.step == pytest.approx(0.04)
    assert c.next_target(0.2) == pytest.approx(0.24)
    down = control(0.6, 0.2)
    assert down.next_target(0.6) == pytest.approx(0.56)
    big = control(0.0, 1.0, steps=1)                 # 1/steps = 1 > max_step
    assert big.step == pytest.approx(0.25)


def test_the_last_step_lands_exactly_on_the_end():
    c = control(0.0, 1.0, steps=1, max_step=1.0)
    assert c.next_target(0.0) == 1.0
    c = control(0.0, 1.0)
    assert c.next_target(1.0 - 0.05) == 1.0 and c.step == pytest.approx(0.05)
    c.step = 0.1
    assert c.next_target(1.0 - 0.1 - 1e-13) == 1.0  # a round-off remainder is taken along
    assert c.done(1.0) and c.done(1.0 - 1e-15) and not c.done(0.999)


def test_growth_only_after_fast_plain_newton():
    c = control()
    c.accepted("newton", 6)
    assert c.step == pytest.approx(0.15)
    c.accepted("newton", 7)
    c.accepted("proximal", 2)
    assert c.step == pytest.approx(0.15)


def test_cuts_stop_at_the_smallest_step():
    c = control()
    cuts = 0
    while c.can_cut():
        c.cut_back()
        cuts += 1
    assert c.step >= 1e-3 and c.step * 0.5 < 1e-3 and cuts == 6   # 0.1 / 2^6 = 1.6e-3


def test_a_branch_switch_restores_the_size_before_the_retries():
    c = control()
    c.retry_shorter(first=True)
    c.retry_shorter(first=False)
    assert c.step == pytest.approx(0.025)
    c.restore_after_switch()
    assert c.step == pytest.approx(0.1)
