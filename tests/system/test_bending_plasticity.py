"""Plastic hinges against hand calculations: a straight cantilever of length L = 1 with a dead
transverse tip force P, linear kinematics, so the moment is M(s) = P (L - s) wherever the
beam yields or not (statically determinate). The return mapping acts at the Gauss points s_g
(2 per element, weights w_g): with yield moment M_p = yield_moment EI and hardening
H_b = hardening EI, a point carries the plastic curvature kp = (M(s_g) - M_p) / H_b once M
exceeds M_p. After unloading no moment is left, so the curvature is kp where the beam
yielded and the permanent tip rotation is sum_g w_g kp(s_g) (exact: P2 rotations have a
linear curvature per element, which matches kp at both Gauss points). Without hardening the
root-most Gauss point becomes a hinge at P_c = M_p / (L - s_1): the collapse load, which
tends to M_p / L as the elements shrink."""
import math

import numpy as np
import pytest
from mpi4py import MPI

from fenics_fiber import load_scene
from fenics_fiber.model.beam_scene import BeamModel
from fenics_fiber.solver.continuation import Continuation
from fenics_fiber.solver.records import ContinuationError

EI, M_P_RATIO, HARDENING, ALPHA = 1e-2, 1.0, 0.2, 1.5     # P = ALPHA EI / L^2
SCENE = """
[geometry]
type = "straight"
elements = {elements}
[material]
EA = 1.0
GA = 0.5
EI = {EI}
[model]
kinematics = "linear"
[load]
type = "tip_force"
alpha = {alpha}
direction = [0.0, 1.0]
[mechanisms.plasticity]
enabled = true
bending = true
yield_moment = {m_p}
hardening = {h}
[solver]
steps = 20
stabilisation = "none"
[output]
xdmf = false
"""


def cantilever(tmp_path, elements, hardening, alpha=ALPHA):
    path = tmp_path / "hinge.toml"
    path.write_text(SCENE.format(elements=elements, EI=EI, alpha=alpha, m_p=M_P_RATIO,
                                 h=hardening))
    s = load_scene(path)
    model = BeamModel(s, MPI.COMM_SELF)
    cont = Continuation(model.forms, model.bcs, model.set_load, model.f_ref, s.solver,
                        MPI.COMM_SELF)
    return model, cont


def gauss_points(elements):
    """Positions and weights of the 2-point Gauss rule on `elements` equal elements of [0, 1]."""
    h = 1.0 / elements
    xi = 0.5 * (1 + np.array([-1, 1]) / math.sqrt(3))
    s = (np.arange(elements)[:, None] + xi[None, :]).ravel() * h
    return s, np.full(s.size, 0.5 * h)


def test_unloaded_hinge_keeps_the_hand_calculated_rotation(tmp_path):
    elements = 8
    model, cont = cantilever(tmp_path, elements, HARDENING)
    cont.run(1.0, 0.0)
    P, M_p, H_b = ALPHA * EI, M_P_RATIO * EI, HARDENING * EI
    s, w = gauss_points(elements)
    kp = np.maximum(P * (1 - s) - M_p, 0.0) / H_b
    peak = model.value("end", "theta")
    assert peak == pytest.approx(P / (2 * EI) + w @ kp, rel=1e-10)     # elastic + plastic
    measures = model.forms.plasticity.measures()
    assert measures["plastic_rotation"] == pytest.approx(w @ kp, rel=1e-10)
    assert measures["hinge_length"] == pytest.approx(w @ (kp > 0), rel=1e-12)
    assert measures["plastic_elongation"] == 0.0           # no axial force, no axial yield
    cont.run(0.0)
    assert model.value("end", "theta") == pytest.approx(w @ kp, rel=1e-10)
    assert all(st.certified and st.stable for st in cont.states)


@pytest.mark.parametrize("elements", [4, 16])
def test_the_collapse_load_is_the_hinge_at_the_root(tmp_path, elements):
    model, cont = cantilever(tmp_path, elements, 0.0)
    with pytest.raises(ContinuationError) as stop:
        cont.run(1.0, 0.0)
    s1 = gauss_points(elements)[0][0]
    collapse = M_P_RATIO / (1 - s1) / ALPHA        # load factor of P_c = M_p / (L - s_1)
    last = stop.value.last_load
    assert last <= collapse * (1 + 1e-12) and cont.states[-1].load == last
    assert last == pytest.approx(collapse, rel=1e-4)   # to the smallest step
    # the computed collapse load tends to M_p / L: 5.6% above it with 4 elements, 1.3% with 16
    assert 0 < last * ALPHA / M_P_RATIO - 1 < {4: 0.056, 16: 0.0134}[elements]
