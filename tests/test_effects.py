"""Only what a scene asks for is built."""


def test_single_beam_builds_no_inclusion_network_or_metrics(run_scene):
    r = run_scene("cantilever")
    e = r["effects"]
    assert e["inclusion"] is None and e["network"] is None and e["metrics"] == []
    assert "axial_force_output" not in e["forms"]                     # xdmf off in this run
    assert e["loads"] == ["dead tip force"]


def test_output_forms_only_when_output_requested(run_scene):
    r = run_scene("cantilever", xdmf=True)
    assert "axial_force_output" in r["effects"]["forms"]
    assert (r["out"] / "beam.xdmf").exists()


def test_displacement_control_builds_no_force_vector(run_scene):
    r = run_scene("toggle", "load.value=0.2")
    assert r["effects"]["loads"] == ["prescribed apex displacement"]


def test_stability_monitor_can_be_switched_off(run_scene):
    r = run_scene("cantilever", "solver.stability=false")
    assert r["effects"]["stability"] == "off"
    assert all(s["negative_eigenvalues"] is None and s["stable"] is None for s in r["states"])
