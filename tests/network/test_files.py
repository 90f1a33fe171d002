"""network.file: a network is used exactly as its file says (checked entry by entry), and a
saved network loaded back gives bitwise the results of the generated one."""
import json

import numpy as np
import pytest
from conftest import ROOT, SCENES, cli_in_process

from fenics_fiber import load_scene
from fenics_fiber.network.cut import network_label, scene_network
from fenics_fiber.network.graph import NetworkError

pytestmark = pytest.mark.network

DATA = ROOT / "tests" / "data" / "lab-networks"
SMALL = ["network.domain_size=8", "load.levels=[0.2, 0.4]", "output.xdmf=false"]


def cli(*args):
    return cli_in_process(*args)


def scene_with(path, *sets):
    return load_scene(SCENES / "paper.toml", [f"network.file='{path}'", *sets])


def test_a_saved_network_loaded_back_gives_bitwise_the_same_run(tmp_path):
    sets = sum((["--set", s] for s in SMALL), [])
    assert cli("network", SCENES / "paper.toml", *sets, "--out", tmp_path / "net").returncode == 0
    generated, loaded = tmp_path / "generated", tmp_path / "loaded"
    assert cli("run", SCENES / "paper.toml", *sets, "--out", generated).returncode == 0
    p = cli("run", SCENES / "paper.toml", *sets, "--set",
            f"network.file='{tmp_path / 'net' / 'network.geom.json'}'", "--out", loaded)
    assert p.returncode == 0, p.stderr[-2000:]
    a, b = (json.loads((d / "results.json").read_text()) for d in (generated, loaded))
    assert len(a["states"]) == len(b["states"])
    for s, t in zip(a["states"], b["states"]):
        assert {k: v for k, v in s.items() if k != "state_sha256"} == \
            {k: v for k, v in t.items() if k != "state_sha256"}
    assert b["effects"]["geometry"].startswith("network file network.geom.json")
    m = json.loads((loaded / "metrics.json").read_text())         # run writes the metrics
    assert [lv["level"] for lv in m["levels"]] == [0.2, 0.4]


def test_a_cut_file_keeps_its_attachment_nodes():
    net = scene_network(scene_with(DATA / "labinp_1001.geom.json"))
    doc = json.loads((DATA / "labinp_1001.geom.json").read_text())
    assert net.attachment.tolist() == doc["attachment"] and len(net.attachment) == 13
    assert np.array_equal(net.nodes, np.array(doc["nodes"]))


def test_an_uncut_file_is_cut_by_the_inclusion_rules():
    net = scene_network(scene_with(ROOT / "data" / "lab-networks" / "lab_1001.geom.json"))
    assert len(net.attachment) > 0 and "cut_segments" in net.report


def test_seed_in_the_file_name_picks_the_seed_file():
    template = ROOT / "data" / "lab-networks" / "lab_{seed}.geom.json"
    s = scene_with(template, "network.seed=1004")
    net = scene_network(s)
    doc = json.loads(template.with_name("lab_1004.geom.json").read_text())
    assert np.array_equal(net.nodes[:3], np.array(doc["nodes"][:3]))
    assert network_label(s) == "network file lab_1004.geom.json"


def test_a_study_of_files_names_the_first_seed_without_one(tmp_path):
    p = cli("study", SCENES / "paper-lab.toml", "--set", "study.seeds=[1001, 1003]",
            "--out", tmp_path / "s")
    assert p.returncode == 2
    line, = p.stderr.strip().splitlines()
    assert "network.file" in line and "(for seed 1003)" in line and "lab_1003" in line, line
    assert "Traceback" not in p.stderr and not (tmp_path / "s" / "seed_1001").exists()


def test_an_inclusion_that_conflicts_with_the_scene(tmp_path):
    with pytest.raises(NetworkError, match="diameter 2 L_f, the scene 3"):
        scene_network(scene_with(DATA / "labinp_1001.geom.json", "inclusion.diameter=3"))


def _variant(tmp_path, **changes):
    doc = json.loads((DATA / "labinp_1001.geom.json").read_text()) | changes
    path = tmp_path / "variant.geom.json"
    path.write_text(json.dumps(doc))
    return path


def test_defects_of_a_file_are_named(tmp_path):
    doc = json.loads((DATA / "labinp_1001.geom.json").read_text())
    nodes = doc["nodes"]
    cases = [
        (dict(domain_size=10.0), "outside the 10 L_f square"),
        (dict(nodes=nodes[:5] + [nodes[3]] + nodes[6:]), "duplicated node"),
        (dict(segments=doc["segments"] + [doc["segments"][7][::-1]]), "listed twice"),
        (dict(inclusion=doc["inclusion"] | {"centers": [[0.0, 0.0]]}), "two or more"),
        (dict(inclusion=doc["inclusion"] | {"centers": [[1.0, 0.0], [0.0, 0.0]]}),
         "the first being inclusion.center"),
        (dict(inclusion=doc["inclusion"] | {"centers": "here"}), "pairs"),
    ]
    for changes, words in cases:
        with pytest.raises(NetworkError, match=words):
            scene_network(scene_with(_variant(tmp_path, **changes)))


def test_short_segments_are_a_stated_warning():
    lines = []
    scene_network(scene_with(DATA / "labinp_1001.geom.json"), warn=lines.append)
    assert len(lines) == 1 and "4 segment(s) shorter than network.min_segment" in lines[0]


def test_metrics_command(tmp_path):
    sets = sum((["--set", s] for s in SMALL), [])
    assert cli("run", SCENES / "paper.toml", *sets, "--out", tmp_path / "r").returncode == 0
    (tmp_path / "r" / "metrics.json").unlink()
    p = cli("metrics", tmp_path / "r")
    assert p.returncode == 0 and (tmp_path / "r" / "metrics.json").exists()
    p = cli("metrics", tmp_path)
    assert p.returncode == 2 and "results.json" in p.stderr and "Traceback" not in p.stderr
