"""Cross-link formation and rupture against hand calculations, on two parallel fibers.

Fiber A lies on y = 0 from x = 0 to 1 and is clamped at x = 1; fiber B lies on y = g0 from
x = 0 to 1, clamped at x = 0, where its rotation is prescribed: theta = -lam phi_max. B turns
rigidly (stress-free), so its tip reaches the distance `capture` from A exactly when
sin(phi) = g0 - capture: the link forms there, welding B's tip to A next to A's clamp. When the
rotation is released (lam -> 0), B is a beam clamped at both ends whose far end stays at the
formed position and rotation: by linear Timoshenko beam theory the link holds it with the
shear force 6 EI phi_f / ((1 + Phi) L^2), Phi = 12 EI / (GA L^2), and the moment
EI phi_f (2 - Phi) / ((1 + Phi) L); the bent fiber's contour exceeds its chord, so the link
also pulls along it with the membrane force EA phi_f^2 / 15 (Euler-Bernoulli shape: a second-
order effect, checked to 1%). The fibers' angle at formation is phi_f: a `max_angle` above it
admits the link at the same load, one below forbids it. Rupture: loaded past formation, the
link breaks where its force reaches the critical force, after which B turns freely again and
nothing stores energy.
"""
import math

import dolfinx
import numpy as np
import pytest
from mpi4py import MPI

from fenics_fiber import compat
from fenics_fiber.model import beam
from fenics_fiber.model.crosslinks import CrossLinks
from fenics_fiber.model.link_events import LinkEvents
from fenics_fiber.network.graph import Network
from fenics_fiber.network.mesh import mesh_network
from fenics_fiber.solver.continuation import Continuation
from fenics_fiber.typed_scene import default_section

pytestmark = pytest.mark.network

EA, GA, EI, L = 1.0, 0.5, 1e-4, 1.0
G0, CAPTURE, PHI_MAX = 0.011, 0.01, 0.002
PHI_F = math.asin(G0 - CAPTURE)
LAM_F = PHI_F / PHI_MAX
SHEAR = 12 * EI / (GA * L**2)


def two_fibers(rupture_force=None, link_stiffness=1e6, max_angle=90.0):
    """The continuation of the two-fiber scene, its links and the dofs of B's tip."""
    net = Network(np.array([[1.0, 0.0], [0.0, 0.0], [0.0, G0], [1.0, G0]]),
                  np.array([[0, 1], [2, 3]]), domain_size=3.0, center=(5.0, 5.0), radius=0.1)
    meshes = mesh_network(net, 8, MPI.COMM_SELF, inclusion=False, order=1)
    forms = beam.build(meshes.fibers, default_section("material", EA=EA, GA=GA, EI=EI),
                       default_section("model"))
    V = forms.V
    vx = compat.vertex_coordinates_by_vertex(meshes.fibers)

    def blocks_at(p):
        return compat.locate_vertex_dofs(V, np.flatnonzero(np.hypot(*(vx - p).T) < 1e-12))
    root_b, g = blocks_at([0.0, G0]), dolfinx.fem.Function(V)
    bcs = [dolfinx.fem.dirichletbc(dolfinx.fem.Function(V), blocks_at([1.0, 0.0])),
           dolfinx.fem.dirichletbc(g, root_b)]

    def set_load(lam):
        g.x.array[3 * root_b + 2] = -lam * PHI_MAX
    constrained = np.unique(np.concatenate([bc.dof_indices()[0] for bc in bcs]))
    links = CrossLinks(V.tabulate_dof_coordinates()[:, :2], compat.cell_dofs(V),
                       link_stiffness * EA, link_stiffness * EI, constrained)
    tags = meshes.fiber_cells
    cell_segment = tags.values[np.argsort(tags.indices)] - 1
    formation = default_section("mechanisms.formation", enabled=True, capture_distance=CAPTURE,
                                max_angle=max_angle, exclude_crossings=True,
                                event_tolerance=1e-9)
    rupture = default_section("mechanisms.rupture", enabled=rupture_force is not None,
                              critical_force=rupture_force or 1.0, event_tolerance=1e-9)
    events = LinkEvents(links, cell_segment, net.nodes, net.segments, EI, formation, rupture)
    cont = Continuation(forms, bcs, set_load, None, default_section("solver"), MPI.COMM_SELF,
                        terms=[links], event_hook=events)
    return cont, links, blocks_at([1.0, G0])[0]


def link_events(cont, kind):
    return [e for e in cont.stats.events if e["event"] == kind]


@pytest.fixture(scope="module")
def formed_and_released():
    cont, links, tip = two_fibers()
    cont.run(0.75, 0.0)
    cont.run(0.0)
    return cont, links, tip


def test_the_link_forms_at_exactly_the_capture_distance(formed_and_released):
    cont, links, _ = formed_and_released
    formed = link_events(cont, "link_formed")
    assert len(formed) == 1 and formed[0]["located"]
    assert formed[0]["load"] == pytest.approx(LAM_F, rel=1e-8)
    assert CAPTURE - 1e-8 < formed[0]["distance"] <= CAPTURE
    assert formed[0]["segments"] == [0, 1] and len(links) == 1
    assert all(s.certified and s.stable for s in cont.states)


@pytest.mark.parametrize("factor, forms", [(2.0, True), (1.3, True), (0.99, False)])
def test_max_angle_admits_the_pair_up_to_its_angle(factor, forms):
    cont, links, _ = two_fibers(max_angle=factor * math.degrees(PHI_F))
    cont.run(0.75, 0.0)
    formed = link_events(cont, "link_formed")
    assert len(links) == len(formed) == int(forms)
    if forms:
        assert formed[0]["load"] == pytest.approx(LAM_F, rel=1e-8)
        assert formed[0]["angle_deg"] == pytest.approx(math.degrees(PHI_F), rel=1e-6)


def test_released_fibers_stay_joined_with_the_hand_calculated_residue(formed_and_released):
    cont, links, tip = formed_and_released
    assert cont.states[-1].load == 0.0 and len(links) == 1
    w = cont.w.x.array.reshape(-1, 3)[tip]
    assert w[0] == pytest.approx(math.cos(PHI_F) - 1.0, abs=1e-9)
    assert w[1] == pytest.approx(-math.sin(PHI_F), abs=1e-9)
    assert w[2] == pytest.approx(-PHI_F, abs=1e-8)
    force, moment = links.forces(cont.w.x.array)
    along = np.array([math.cos(PHI_F), -math.sin(PHI_F)])
    normal = np.array([math.sin(PHI_F), math.cos(PHI_F)])
    shear = 6 * EI * PHI_F / ((1 + SHEAR) * L**2)
    assert abs(force[0] @ normal) == pytest.approx(shear, rel=1e-4)
    assert abs(force[0] @ along) == pytest.approx(EA * PHI_F**2 / 15, rel=1e-2)
    assert abs(moment[0]) == pytest.approx(EI * PHI_F * (2 - SHEAR) / ((1 + SHEAR) * L),
                                           rel=1e-3)


def test_the_link_breaks_at_the_critical_force_and_releases_the_fiber():
    target = 3e-7                                      # EA units
    # a softer penalty: the gap of a link carrying 3e-7 EA at k_u = 1e6 EA/L_f is 3e-13 L_f,
    # within a few hundred ulps of the offsets it is the difference of
    cont, links, _ = two_fibers(rupture_force=target / (math.pi**2 * EI), link_stiffness=1e4)
    cont.run(1.0, 0.0)
    broken = link_events(cont, "link_broken")
    assert len(link_events(cont, "link_formed")) == 1 and len(broken) == 1
    assert broken[0]["located"] and broken[0]["force"] == pytest.approx(target, rel=1e-6)
    # hand calculation: the shear and membrane forces of the extra root rotation dphi
    lam = broken[0]["load"]
    dphi = (lam - LAM_F) * PHI_MAX
    hand = math.hypot(6 * EI * dphi / ((1 + SHEAR) * L**2), EA * dphi**2 / 15)
    assert hand == pytest.approx(target, rel=1e-3)
    assert len(links) == 0 and cont.states[-1].load == 1.0
    assert cont.states[-1].energy < 1e-20          # B turns rigidly, A is unloaded
    assert all(s.certified and s.stable for s in cont.states)


def test_a_formed_link_is_stress_free_and_its_state_not_re_solved(formed_and_released):
    """The link's gap and rotation mismatch are exactly zero at the state it forms at, so the
    residual is unchanged: the event's state is certified without a Newton iteration."""
    cont, _, _ = formed_and_released
    at = [s for s in cont.states if s.how == "event"]
    assert len(at) == 1 and at[0].iterations == 0 and at[0].certified and at[0].stable
    fresh, links, _ = two_fibers()
    fresh.run(0.3, 0.0)
    w = fresh.x.array.copy()
    links.add(w, 3, 0.5, 12, 0.25, (0, 1))
    force, moment = links.forces(w)
    assert not force.any() and not moment.any()
