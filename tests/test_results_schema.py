"""Every key a run writes is documented in docs/results.md (the schema of the files)."""
import json
import re

import pytest
from conftest import ROOT, SCENES

from fenics_fiber import load_scene
from fenics_fiber.experiment import network_program

DOC = (ROOT / "docs" / "results.md").read_text()


def section(title: str) -> set:
    """The backticked names of one '## title' section of docs/results.md."""
    m = re.search(rf"^## {re.escape(title)}\n(.*?)(?=^## |\Z)", DOC, flags=re.M | re.S)
    assert m, title
    return set(re.findall(r"`([\w.]+)`", m.group(1)))


def undocumented(obj: dict, title: str) -> set:
    return set(obj) - section(title) - {"checksum"}


@pytest.fixture(scope="module")
def network_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("schema")
    s = load_scene(SCENES / "paper.toml", ["network.domain_size=8", "load.levels=[0.2]",
                                           "output.xdmf=false"])
    network_program.run(s, out, progress=lambda *a: None)
    return out


def test_network_results(network_run):
    from fenics_fiber.io.files import read_json
    branch = read_json(network_run / "branches" / "recovery_0.2000.json")
    assert not undocumented(branch, "branch record")
    for st in branch["states"]:
        assert not undocumented(st, "states[]")
    assert not undocumented(branch["solver"], "results.json")
    assert not undocumented(branch["marks_done"][0], "branch record")
    run = read_json(network_run / "run.json")
    assert not undocumented(run, "run.json")
    assert not undocumented(run["invocations"][0], "invocations[]")


def test_plastic_states_and_beams(tmp_path):
    s = load_scene(SCENES / "paper.toml", ["network.domain_size=8", "load.levels=[0.2]",
                                           "output.xdmf=false",
                                           "mechanisms.plasticity.enabled=true",
                                           "mechanisms.plasticity.yield_strain=0.002"])
    (tmp_path / "net").mkdir()
    doc = network_program.run(s, tmp_path / "net", progress=lambda *a: None)
    assert doc["effects"]["mechanisms"] == ["plasticity"]
    for st in doc["states"]:
        assert not undocumented(st, "states[]")
    from fenics_fiber.experiment import single_beam
    b = load_scene(SCENES / "cantilever.toml", ["mechanisms.plasticity.enabled=true",
                                                "mechanisms.plasticity.bending=true",
                                                "load.unload=true", "output.xdmf=false"])
    beam = single_beam.run(b, tmp_path)
    assert not undocumented(beam["effects"], "results.json")
    for st in beam["states"]:
        assert not undocumented(st, "states[]")
        assert not undocumented(st["plasticity"], "states[]")


@pytest.mark.network
def test_formation_states_and_events(tmp_path):
    s = load_scene(SCENES / "paper.toml", ["network.domain_size=8", "load.levels=[0.3]",
                                           "output.xdmf=false",
                                           "mechanisms.formation.enabled=true",
                                           "mechanisms.rupture.enabled=true",
                                           "mechanisms.rupture.critical_force=1"])
    doc = network_program.run(s, tmp_path, progress=lambda *a: None)
    assert doc["effects"]["mechanisms"] == ["formation", "rupture"]
    for st in doc["states"]:
        assert not undocumented(st, "states[]")
    events = [e for b in doc["branches"] for e in
              json.loads((tmp_path / "branches" / f"{b['name']}.json").read_text())
              ["solver"]["events"]]
    kinds = {e["event"] for e in events}
    assert {"link_formed", "link_broken"} <= kinds
    for e in events:
        assert not undocumented(e, "results.json")


@pytest.mark.network
def test_network_results_document(network_run, tmp_path):
    import subprocess
    import sys
    out = tmp_path / "cli"
    p = subprocess.run([sys.executable, "-m", "fenics_fiber.cli", "run",
                        str(SCENES / "paper.toml"), "--set", "network.domain_size=8",
                        "--set", "load.levels=[0.2]", "--set", "output.xdmf=false",
                        "--out", str(out)], capture_output=True, text=True, cwd=ROOT)
    assert p.returncode == 0, p.stderr[-2000:]
    doc = json.loads((out / "results.json").read_text())
    assert not undocumented(doc, "results.json")
    assert not undocumented(doc["effects"], "results.json")
    assert not undocumented(doc["timing"], "results.json")
    assert not undocumented(doc["recoveries"][0], "recoveries[] (static)")
    assert not undocumented(doc["recoveries"][0]["final"], "recoveries[] (static)")
    assert not undocumented(doc["branches"][0], "branches[]")


def test_beam_results(run_scene):
    r = run_scene("cantilever", "load.alpha=1")
    for key in ("tip",):
        assert key in r
    assert not undocumented({k: v for k, v in r.items() if k != "out"}, "results.json")
    assert not undocumented(r["states"][-1], "states[]")
    assert not undocumented(r["timing"], "results.json")
    assert not undocumented(r["solver"]["timing"], "results.json")


def test_cycles_results(tmp_path):
    from fenics_fiber.io.files import read_json
    s = load_scene(SCENES / "paper.toml", ["network.domain_size=8", "load.levels=[0.2]",
                                           "output.xdmf=false", "load.program=cycles",
                                           "load.cycles=2", "probe.enabled=true"])
    doc = network_program.run(s, tmp_path, progress=lambda *a: None)
    later = [st for st in doc["states"] if "cycle" in st]
    assert later and all(not undocumented(st, "states[]") for st in later)
    assert [r.get("cycle") for r in doc["recoveries"]] == [None, 2]
    assert not undocumented(doc["recoveries"][1], "recoveries[] (static)")
    assert not undocumented(doc["probes"][-1], "results.json")
    branch = read_json(tmp_path / "branches" / "cycle2_recovery_0.2000.json")
    assert not undocumented(branch, "branch record")


def test_train_sweep_results(tmp_path):
    s = load_scene(SCENES / "paper.toml", ["network.domain_size=8", "load.levels=[0.1, 0.2]",
                                           "output.xdmf=false", "load.program=train_sweep",
                                           "load.train_level=0.1", "load.cycles=1"])
    doc = network_program.run(s, tmp_path, progress=lambda *a: None)
    assert {st.get("stage") for st in doc["states"]} == {"train", "sweep"}
    for st in doc["states"]:
        assert not undocumented(st, "states[]")
    for r in doc["recoveries"]:
        assert not undocumented(r, "recoveries[] (static)")


@pytest.mark.network
def test_several_inclusions_results(tmp_path):
    import subprocess
    import sys
    sets = ["network.domain_size=12", "network.seed=2", "load.levels=[0.2]",
            "load.record_every=0.1", "output.xdmf=false", "load.recover_order=reversed"]
    p = subprocess.run([sys.executable, "-m", "fenics_fiber.cli", "run",
                        str(SCENES / "two-inclusions.toml"), *sum((["--set", x] for x in sets), []),
                        "--out", str(tmp_path)], capture_output=True, text=True, cwd=ROOT)
    assert p.returncode == 0, p.stderr[-2000:]
    doc = json.loads((tmp_path / "results.json").read_text())
    assert all(not undocumented(st, "states[]") for st in doc["states"])
    assert all({"inclusion_strains", "inclusion_forces"} <= set(st) for st in doc["states"])
    m = json.loads((tmp_path / "metrics.json").read_text())
    metrics = (ROOT / "docs" / "metrics.md").read_text()
    between = m["levels"][0]["contracted"]["between"]["1-2"]
    for key in ["between", "inclusions", "band", "control", *between["band"],
                *m["inclusions"][0]]:
        assert f"`{key}`" in metrics, key
