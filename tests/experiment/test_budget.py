"""The run's size estimate counts the load marks of each load program (hand counts)."""
import pytest
from conftest import SCENES

from fenics_fiber import load_scene
from fenics_fiber.experiment.budget import load_marks

BASE = ["load.levels=[0.2, 0.4]", "load.record_every=0.02"]


@pytest.mark.parametrize("sets, marks", [
    ([], (20 + 2) + (30 + 2)),                          # contraction to 0.4, two recoveries
    (["load.program=cycles", "load.cycles=3"], 54 + 2 * (2 * 11 + 2 * 21)),
    (["load.program=train_sweep", "load.cycles=2", "load.train_level=0.3"],
     2 * 2 * 16 + (2 * 11 + 2 * 21)),
])
def test_load_marks_of_each_program(sets, marks):
    assert load_marks(load_scene(SCENES / "paper.toml", BASE + sets)) == pytest.approx(marks)
