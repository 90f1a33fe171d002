"""Probe stiffness against exact answers: a star of straight radial fibers between the rigid
inclusion and a clamped outer boundary (k = n EA R^2 / l exactly, geometrically exact bars,
virgin, contracted and recovered);
on a network, the force difference equals the energy's second difference, and with the elastic
model the recovered matrix probes as the virgin one."""
import json
import subprocess
import sys

import pytest
from conftest import ROOT, SCENES

pytestmark = pytest.mark.network

R, L, N_FIBERS = 1.0, 3.6, 4


def run(out, *sets):
    args = [sys.executable, "-m", "fenics_fiber.cli", "run", str(SCENES / "paper.toml"),
            *sum((["--set", s] for s in ["output.xdmf=false", "probe.enabled=true", *sets]),
                 []), "--out", str(out)]
    p = subprocess.run(args, capture_output=True, text=True, cwd=ROOT)
    assert p.returncode == 0, p.stderr[-2000:]
    assert "Warning" not in p.stderr
    return json.loads((out / "results.json").read_text())


def star(path):
    """4 radial fibers from the inclusion (radius R) to nodes L further out, clamped there
    (within 0.5 L_f of the edge of a 10 L_f domain)."""
    nodes, segments = [], []
    for k, (cx, cy) in enumerate([(1, 0), (0, 1), (-1, 0), (0, -1)]):
        nodes += [[R * cx, R * cy], [(R + L) * cx, (R + L) * cy]]
        segments.append([2 * k, 2 * k + 1])
    path.write_text(json.dumps({
        "format": "fenics_fiber.network/1", "nodes": nodes, "segments": segments,
        "attachment": [0, 2, 4, 6], "inclusion": {"center": [0.0, 0.0], "radius": R},
        "domain_size": 10.0}))
    return path


def test_star_of_radial_fibers_has_the_analytic_radial_stiffness(tmp_path):
    """A straight bar's axial strain is exactly its stretch, so W = n EA R^2 eps^2 / (2 L) at
    every eps: the contracted state at 20% has the same stiffness and the force k eps."""
    doc = run(tmp_path / "out", f"network.file={star(tmp_path / 'star.geom.json')}",
              "network.boundary=clamped", "load.levels=[0.2]",
              "probe.at=['virgin', 'contracted', 'recovered']")
    exact = N_FIBERS * 1.0 * R**2 / L           # EA = 1
    assert [p["at"] for p in doc["probes"]] == ["virgin", "contracted", "recovered"]
    for p in doc["probes"]:
        assert p["stiffness"] == pytest.approx(exact, rel=1e-9)
        assert p["stiffness_from_energy"] == pytest.approx(exact, rel=1e-9)
        assert p["force"] == pytest.approx(exact * p["eps_r"], rel=1e-9, abs=1e-12)
        assert p["certified"]
    for p in doc["probes"][::2]:
        # the expansion compresses each fiber by EA d R / L = 2.8e-3 > its clamped Euler load
        # 4 pi^2 EI / L^2 = 3.0e-4: the straight state it probes is certified, but unstable
        assert p["points"]["plus"]["stable"] and not p["points"]["minus"]["stable"]
    assert doc["probes"][1]["eps_r"] == doc["probes"][1]["level"] == 0.2


def test_network_probe_is_consistent_and_elastic_recovery_probes_as_virgin(tmp_path):
    doc = run(tmp_path / "out", "network.domain_size=10", "load.levels=[0.2, 0.4]",
              "probe.at=['virgin', 'contracted', 'recovered']")
    virgin, *contracted, = [p for p in doc["probes"] if p["at"] != "recovered"]
    recovered = [p for p in doc["probes"] if p["at"] == "recovered"]
    assert len(recovered) == 2 and virgin["stiffness"] > 0
    assert [p["eps_r"] for p in contracted] == [0.2, 0.4]
    assert all(p["stiffness"] != pytest.approx(virgin["stiffness"], rel=1e-3) for p in contracted)
    for p in doc["probes"]:
        assert p["certified"]
        # O(d^2) agreement of the two central differences (d = 0.01)
        assert p["stiffness_from_energy"] == pytest.approx(p["stiffness"], rel=5e-3)
    for p in recovered:
        assert p["stiffness"] == pytest.approx(virgin["stiffness"], rel=1e-9)
    # probing changes nothing: the run's own states are those of a run without probes
    plain = subprocess.run([sys.executable, "-m", "fenics_fiber.cli", "run",
                            str(SCENES / "paper.toml"), "--set", "output.xdmf=false", "--set",
                            "network.domain_size=10", "--set", "load.levels=[0.2, 0.4]",
                            "--out", str(tmp_path / "plain")], capture_output=True, cwd=ROOT)
    assert plain.returncode == 0
    ref = json.loads((tmp_path / "plain" / "results.json").read_text())
    assert [s["energy"] for s in ref["states"]] == [s["energy"] for s in doc["states"]]


def test_plastic_recovery_probes_differently_from_virgin(tmp_path):
    doc = run(tmp_path / "out", "network.domain_size=10", "load.levels=[0.4]",
              "mechanisms.plasticity.enabled=true", "mechanisms.plasticity.yield_strain=0.002")
    virgin, recovered = doc["probes"]
    assert virgin["certified"] and recovered["certified"]
    assert abs(recovered["force"]) > 1e-6                # the locked-in residual stress
    assert recovered["stiffness"] != pytest.approx(virgin["stiffness"], rel=1e-6)
