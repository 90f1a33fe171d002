"""A sweep on a small network (6 L_f, 2 seeds, one level): its variants, serial = 2 ranks, an
extended sweep reusing finished variants, figures, and one-line refusals."""
import json
import shutil
import subprocess
import sys

import pytest
from conftest import ENV_BEFORE_MPI, ROOT, SCENES, mpirun
from test_study import numbers

import fenics_fiber as ff
from fenics_fiber.errors import FenicsFiberError
from fenics_fiber.experiment.sweep import parse_vary, variant_name, variants

pytestmark = pytest.mark.network

FIXED = ["network.domain_size=6", "output.xdmf=false", "load.levels=[0.2]",
         "study.seeds=[1, 2]"]
VARY = "material.EI=[0.0001, 0.0004]"


def sweep(out, *vary, mpi=0):
    args = [sys.executable, "-m", "fenics_fiber.cli", "sweep", str(SCENES / "paper.toml"),
            "--out", str(out), *sum((["--vary", v] for v in vary), []),
            *sum((["--set", s] for s in FIXED), [])]
    if mpi:
        args = mpirun(mpi) + args
    return subprocess.run(args, capture_output=True, text=True, cwd=ROOT, timeout=900,
                          env=ENV_BEFORE_MPI)


@pytest.fixture(scope="module")
def serial(tmp_path_factory):
    out = tmp_path_factory.mktemp("sweep") / "serial"
    r = sweep(out, VARY)
    assert r.returncode == 0, r.stderr[-2000:]
    return out


def test_variants_are_the_product_of_the_varied_values():
    scene = ff.load_scene(SCENES / "paper.toml", FIXED)
    made = variants(scene, [parse_vary("material.EI=[1e-4, 2e-4]"),
                            parse_vary("load.record_every=0.05")])
    assert [values for values, _ in made] == [
        {"material.EI": 1e-4, "load.record_every": 0.05},
        {"material.EI": 2e-4, "load.record_every": 0.05}]
    assert [v.material.EI for _, v in made] == [1e-4, 2e-4]
    assert variant_name(made[0][0]) == "material.EI=0.0001,load.record_every=0.05"
    assert variant_name({"network.file": "a/b.json"}) == "network.file=a_b.json"


@pytest.mark.parametrize("vary, names", [
    (["material.EI=[1e-4, 1e-4]"], "material.EI"),
    (["material.EI=[]"], "material.EI"),
    (["material.EI=[-1, 1]"], "material.EI"),
    (["material.EI=[1]", "material.EI=[2]"], "material.EI"),
    (["network.seed=[1, 2]"], "study.seeds"),
    ([], "--vary")])
def test_a_bad_vary_is_refused_in_one_line_naming_it(vary, names):
    scene = ff.load_scene(SCENES / "paper.toml", FIXED)
    with pytest.raises(FenicsFiberError) as err:
        ff.sweep(scene, vary, "/nonexistent/never-made")
    assert names in str(err.value) and "\n" not in str(err.value)


def test_each_variant_is_a_study_and_sweep_json_holds_its_numbers(serial):
    sw = ff.open_sweep(serial)
    assert sw.variants == ["material.EI=0.0001", "material.EI=0.0004"]
    for name, ei in zip(sw.variants, (1e-4, 4e-4)):
        study = sw.study(name)
        assert study.completed_seeds == [1, 2]
        assert study.document["scene"]["material"]["EI"] == ei
        entry = next(v for v in sw.document["variants"] if v["name"] == name)
        assert entry["values"] == {"material.EI": ei}
        assert entry["levels"] == study.document["levels"]
    # the stiffer fibers: a different contracted state, so the variants really differ
    a, b = (sw.study(n).document["levels"][0]["contracted"]["energy_total"]["mean"]
            for n in sw.variants)
    assert a != b


@pytest.mark.skipif(shutil.which("mpirun") is None, reason="no mpirun on this system")
@pytest.mark.mpi
def test_two_ranks_give_the_serial_numbers(serial, tmp_path):
    r = sweep(tmp_path / "two", VARY, mpi=2)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    assert "[rank 1]" in r.stdout
    a = json.loads((serial / "sweep.json").read_text())
    b = json.loads((tmp_path / "two" / "sweep.json").read_text())
    assert b["timing"]["ranks"] == 2
    for va, vb in zip(a["variants"], b["variants"]):
        assert va["name"] == vb["name"]
        assert (numbers(va) == numbers(vb)).all()


def test_an_extended_sweep_computes_only_the_new_variant(serial, tmp_path):
    out = tmp_path / "extended"
    shutil.copytree(serial, out)
    r = sweep(out, "material.EI=[0.0001, 0.0004, 0.0016]")
    assert r.returncode == 0, r.stderr[-2000:]
    assert r.stdout.count("finished earlier, skipped") == 4
    assert "material.EI=0.0016: seed 1: complete" in r.stdout
    assert ff.open_sweep(out).variants[-1] == "material.EI=0.0016"


def test_figures_of_a_sweep(serial, tmp_path):
    out = tmp_path / "drawn"
    shutil.copytree(serial, out)
    written = ff.figures(out)
    names = {p.name for p in written}
    assert "sweep_xi_vs_material.EI.png" in names and "sweep_xi_vs_material.EI.pdf" in names
    assert all(p.stat().st_size > 1000 for p in written)


def test_a_damaged_sweep_json_is_named_and_not_used(serial, tmp_path):
    out = tmp_path / "damaged"
    shutil.copytree(serial, out)
    path = out / "sweep.json"
    path.write_text(path.read_text().replace('"material.EI": 0.0004', '"material.EI": 0.0005'))
    with pytest.raises(FenicsFiberError) as err:
        ff.open_sweep(out)
    assert str(path) in str(err.value) and "checksum" in str(err.value)
    r = subprocess.run([sys.executable, "-m", "fenics_fiber.cli", "figures", str(out)],
                       capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1
    assert str(path) in r.stderr and not (out / "figures").exists()
