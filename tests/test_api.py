"""The Python interface: a scene loaded, varied and run from Python gives the command line's
results, read back verified; a study serial and on two MPI ranks."""
import dataclasses
import json
import shutil
import subprocess
import sys

import numpy as np
import pytest
from conftest import ENV_BEFORE_MPI, ROOT, SCENES, run_cli, mpirun

import fenics_fiber as ff
from fenics_fiber.io.files import DamagedFile
from fenics_fiber.scene import SceneError

NETWORK = {"network.domain_size": 8, "load.levels": [0.2], "output.xdmf": False}


def test_scene_variants_are_validated_and_frozen():
    s = ff.load_scene(SCENES / "cantilever.toml", {"load.alpha": 3})
    assert s.load.alpha == 3.0 and s.overrides == ("load.alpha=3",)
    assert ff.load_scene(SCENES / "cantilever.toml", ["load.alpha=3"]) == s
    t = s.replace(**{"mechanisms.plasticity.enabled": True, "load.levels": [0.5, 0.9]})
    assert t.mechanisms.plasticity.enabled and t.load.levels == (0.5, 0.9)
    assert t.mechanisms.plasticity.yield_strain == s.mechanisms.plasticity.yield_strain
    assert not s.mechanisms.plasticity.enabled                  # s itself is unchanged
    assert ff.Scene.from_dict(t.to_dict()) == t
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.load.alpha = 4.0
    with pytest.raises(SceneError, match="scene key 'load.alpha'"):
        s.replace(**{"load.alpha": -1})
    with pytest.raises(SceneError, match="scene key 'load.nonsense'"):
        s.replace(**{"load.nonsense": 1})
    with pytest.raises(SceneError, match="scene key 'geometry.type'"):
        ff.Scene.from_dict({"geometry": {"type": "spiral"}})


def test_a_seed_variant_keeps_the_provenance_and_is_another_run():
    from fenics_fiber.scene import run_identity
    s = ff.load_scene(SCENES / "paper.toml", ["network.domain_size=8"])
    t = s.for_seed(5)
    assert t.network.seed == 5 and s.network.seed != 5
    assert (t.file, t.overrides) == (s.file, s.overrides)     # the seed is the study's, no --set
    assert t.to_dict() == s.replace(**{"network.seed": 5}).to_dict()
    assert t.identity() == run_identity(t.to_dict()) != s.identity()
    u = s.with_network_file("x/{seed}.geom.json")
    assert u.network_file() == f"x/{s.network.seed}.geom.json"
    assert u.network_file(3) == "x/3.geom.json"


def test_a_section_for_assembling_a_model_and_as_json():
    from fenics_fiber.scene import defaults
    from fenics_fiber.typed_scene import as_dict, default_section
    solver = default_section("solver", steps=7)
    assert solver.steps == 7 and solver.max_step == defaults()["solver"]["max_step"]
    inc = ff.load_scene(SCENES / "two-inclusions.toml").inclusion
    assert isinstance(inc.centers, tuple) and isinstance(inc.centers[0], tuple)
    assert as_dict(inc)["centers"] == ff.load_scene(SCENES / "two-inclusions.toml") \
        .to_dict()["inclusion"]["centers"]
    assert isinstance(as_dict(inc)["centers"][0], list)
    with pytest.raises(TypeError):
        default_section("solver", no_such_key=1)


def test_a_cantilever_from_python_is_the_command_line_run(tmp_path):
    r = ff.run(ff.load_scene(SCENES / "cantilever.toml", {"load.alpha": 3}), tmp_path / "api")
    assert isinstance(r.states[-1].energy, float) and r.states[-1].certified
    assert r.states[-1].phase is None and r.error is None
    again = ff.open_run(tmp_path / "api")
    assert again.states == r.states and again.scene == r.scene
    cli = run_cli("cantilever", tmp_path / "cli", ["load.alpha=3"])
    assert [s.record for s in r.states] == cli["states"]          # one recipe: bitwise
    f = r.fields(r.states[-1])
    assert f["u"].shape == f["x"].shape and len(f["axial_force"]) == len(f["cells"])
    # the fields' tip is the recorded tip (the last vertex of the beam)
    tip = int(np.argmax(f["x"][:, 0]))
    assert f["u"][tip, 1] == pytest.approx(r.states[-1].record["tip"]["u_y"], abs=1e-12)


def test_a_damaged_file_of_a_run_is_one_line_naming_it(tmp_path):
    r = ff.run(ff.load_scene(SCENES / "cantilever.toml"), tmp_path / "beam")
    path = r.directory / "results.json"
    path.write_text(path.read_text().replace('"certified": true', '"certified": false', 1))
    with pytest.raises(DamagedFile, match="results.json: results fails its checksum"):
        ff.open_run(r.directory)
    with pytest.raises(DamagedFile, match="not a run directory"):
        ff.open_run(tmp_path / "nothing")


@pytest.fixture(scope="module")
def network_run(tmp_path_factory):
    return ff.run(ff.load_scene(SCENES / "paper.toml", NETWORK),
                  tmp_path_factory.mktemp("api") / "net")


def test_a_network_run_gives_its_records_fields_and_network(network_run):
    r = network_run
    phases = {s.phase for s in r.states}
    assert phases == {"contraction", "recovery"} and r.metrics["levels"]
    assert all(s.certified for s in r.states)
    net = r.network
    f = r.fields(r.states[-1])
    assert f["u"].shape == f["x"].shape and len(f["theta"]) == len(f["x"])
    assert len(f["segment_axial_force"]) == len(net.segments) == len(f["excess_length"])
    assert f["cells"].shape[1] == 3 and f["cells"].max() < len(f["x"])


def test_a_state_as_a_pyvista_mesh(network_run):
    pytest.importorskip("pyvista")
    f = network_run.fields(-1)
    grid = network_run.to_pyvista(-1)
    assert grid.n_cells == len(f["cells"]) and grid.n_points == len(f["x"])
    assert np.array_equal(grid.point_data["u"][:, :2], f["u"])


def test_a_damaged_state_file_is_refused_when_the_run_is_opened(network_run, tmp_path):
    copy = tmp_path / "copy"
    shutil.copytree(network_run.directory, copy)
    name = network_run.states[3].record["state_file"]
    data = bytearray((copy / name).read_bytes())
    data[len(data) // 2] ^= 0xFF
    (copy / name).write_bytes(bytes(data))
    with pytest.raises(DamagedFile, match=f"{name}: state fails its checksum"):
        ff.open_run(copy)


STUDY_SCRIPT = """
import json, sys
import fenics_fiber as ff
scene = ff.load_scene(sys.argv[1], json.loads(sys.argv[2]))
st = ff.study(scene, sys.argv[3])
from mpi4py import MPI
with open(f"{{sys.argv[4]}}.{{MPI.COMM_WORLD.rank}}", "w") as f:
    json.dump({{"completed": st.completed_seeds, "ranks": st.document["timing"]["ranks"],
               "states": [[s.record for s in st.run(k).states] for k in st.seeds]}}, f)
"""


@pytest.mark.mpi
def test_a_study_from_python_serial_and_on_two_ranks(tmp_path):
    changes = NETWORK | {"study.seeds": [1, 2]}
    st = ff.study(ff.load_scene(SCENES / "paper.toml", changes), tmp_path / "serial")
    assert st.completed_seeds == [1, 2] and st.document["timing"]["ranks"] == 1
    assert ff.open_study(tmp_path / "serial").document == st.document
    script = tmp_path / "study.py"
    script.write_text(STUDY_SCRIPT.format())
    p = subprocess.run(mpirun(2) + [sys.executable, str(script), str(SCENES / "paper.toml"),
                                    json.dumps(changes), str(tmp_path / "mpi"),
                                    str(tmp_path / "rank")],
                       capture_output=True, text=True, cwd=ROOT, env=ENV_BEFORE_MPI,
                       timeout=600)
    assert p.returncode == 0, p.stderr[-2000:]
    for rank in (0, 1):                             # every rank gets the study
        doc = json.loads((tmp_path / f"rank.{rank}").read_text())
        assert doc["completed"] == [1, 2] and doc["ranks"] == 2
        # each network's states do not depend on which rank solved it (bitwise)
        assert doc["states"] == [[s.record for s in st.run(k).states] for k in (1, 2)]
    with pytest.raises(ff.FenicsFiberError, match="has no seed 3"):
        st.run(3)


def test_the_readme_python_example_runs_as_written(tmp_path, monkeypatch):
    text = (ROOT / "README.md").read_text()
    code = text.split("## From Python", 1)[1].split("```python\n", 1)[1].split("```", 1)[0]
    assert len(code.strip().splitlines()) <= 15
    monkeypatch.chdir(tmp_path)
    (tmp_path / "scenes").symlink_to(SCENES)
    namespace = {}
    exec(compile(code, "README.md", "exec"), namespace)
    assert (tmp_path / "out/python/energy.png").stat().st_size > 0
    assert namespace["same"].states == namespace["r"].states
    assert namespace["energies"][-1] > 0 and namespace["fields"]["u"].shape[1] == 2
