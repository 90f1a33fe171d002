"""The figure footer names every mechanism that was on, with its settings."""
from fenics_fiber import scene
from fenics_fiber.analysis.provenance import mechanisms_text


def test_no_mechanism_no_text():
    assert mechanisms_text(scene.defaults()) == ""


def test_formation_and_rupture_are_named_with_their_settings():
    s = scene.defaults()
    s["mechanisms.formation"].update(enabled=True, capture_distance=0.02)
    s["mechanisms.rupture"].update(enabled=True, critical_force=1.0)
    text = mechanisms_text(s)
    assert "formation capture 0.02 L_f, max angle 90 deg, link stiffness 1e+06" in text
    assert "crossings excluded" in text and "rupture of formed links at 1 Euler loads" in text
    assert "plasticity" not in text


def test_joint_rupture_names_its_criterion():
    s = scene.defaults()
    s["mechanisms.rupture"].update(enabled=True, applies_to="all", criterion="interaction",
                                   critical_force=2.0, critical_shear=0.5, critical_moment=0.1)
    text = mechanisms_text(s)
    assert "rupture of links and joints, interaction criterion, N_c 2 Euler loads" in text
    assert "V_c 0.5, M_c 0.1 EI/L_f" in text
