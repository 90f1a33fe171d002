"""The proximal fallback's jump along a crawling mode (solver/proximal.py `_passage_jump`),
on a stand-in with a known potential."""
from types import SimpleNamespace

import numpy as np

from fenics_fiber.solver.proximal import PASSAGE_DOUBLINGS, _passage_jump


def stand_in(x0, potential):
    """What _passage_jump uses of a Continuation: the iterate x and potential(lam)."""
    cont = SimpleNamespace(x=SimpleNamespace(array=np.array(x0, float)))
    cont.potential = lambda lam: potential(cont.x.array)
    return cont


def test_the_jump_goes_as_far_as_the_potential_keeps_decreasing():
    # minimum at x = 5 on the line: 2, 4, 8 moves of 0.5 reach 1, 2, 4; 16 moves (8) rise
    cont = stand_in([0.0, 1.0], lambda x: (x[0] - 5.0) ** 2 + x[1] ** 2)
    assert _passage_jump(cont, 0.0, np.array([0.5, 0.0]))
    np.testing.assert_array_equal(cont.x.array, [4.0, 1.0])


def test_no_jump_uphill_and_none_beyond_the_last_doubling():
    cont = stand_in([0.0], lambda x: x[0] ** 2)
    assert not _passage_jump(cont, 0.0, np.array([0.1]))
    np.testing.assert_array_equal(cont.x.array, [0.0])
    cont = stand_in([0.0], lambda x: -x[0])          # downhill for ever
    assert _passage_jump(cont, 0.0, np.array([1.0]))
    assert cont.x.array[0] == 2.0 ** PASSAGE_DOUBLINGS
