"""Bad input of every kind: exit 2, one line on stderr naming the key or file, no traceback,
and nothing written that a later run would read as valid."""
import json
import os
import subprocess
import sys

import pytest
from conftest import ENV_BEFORE_MPI, ROOT, SCENES, cli_in_process, mpirun

from fenics_fiber.io.files import write_json

PAPER = str(SCENES / "paper.toml")
SMALL = ["--set", "network.domain_size=8", "--set", "load.levels=[0.2]",
         "--set", "output.xdmf=false"]


def cli(*args, cwd=ROOT):
    return subprocess.run([sys.executable, "-m", "fenics_fiber.cli", *map(str, args)],
                          capture_output=True, text=True, cwd=cwd)


def refused(p, *words, running=False, prog="fenics-fiber"):
    """Exit 2 and exactly one line on stderr (`prog: error: ...`) containing every word; no
    traceback. A run that had started (`running`) may have printed its per-state progress
    lines before."""
    lines = p.stderr.strip().splitlines()
    if running:
        assert not any("HDF5" in line or "Error" in line for line in lines), p.stderr[-1500:]
        lines = [line for line in lines if "Newton iterations" not in line]
    assert p.returncode == 2, (p.returncode, p.stderr[-1500:])
    assert len(lines) == 1 and lines[0].startswith(f"{prog}: error:"), p.stderr[-1500:]
    assert "Traceback" not in p.stderr + p.stdout
    for w in words:
        assert w in lines[0], (w, lines[0])
    return lines[0]


# -- scene files ---------------------------------------------------------------------------
def test_scene_not_utf8(tmp_path):
    bad = tmp_path / "latin1.toml"
    bad.write_bytes("[scene]\nname = 'caf\xe9'\n".encode("latin-1"))
    refused(cli("run", bad, "--out", tmp_path / "o"), str(bad), "UTF-8")
    assert not (tmp_path / "o").exists()


def test_scene_is_a_directory(tmp_path):
    refused(cli("run", tmp_path, "--out", tmp_path / "o"), str(tmp_path))


@pytest.mark.skipif(os.geteuid() == 0, reason="root reads files without permission")
def test_scene_unreadable(tmp_path):
    bad = tmp_path / "secret.toml"
    bad.write_text("[geometry]\ntype = 'straight'\n")
    bad.chmod(0)
    refused(cli("run", bad, "--out", tmp_path / "o"), str(bad), "cannot read")


def test_empty_scene_is_refused(tmp_path):
    empty = tmp_path / "empty.toml"
    empty.write_text("# nothing but a comment\n")
    refused(cli("run", empty, "--out", tmp_path / "o"), str(empty), "empty")
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("override,key", [
    ("network.domain_size=inf", "network.domain_size"),
    ("network.domain_size=1e6", "network.domain_size"),
    ("network.valency=[1e308, 1e308]", "network.valency"),
    ("material.EA=1e308", "material.EA"),
    ("load.record_every=1e-9", "load.record_every"),
    ("geometry.angle=nan", "geometry.angle"),
    ("load.imperfection=inf", "load.imperfection"),
    ("network.anneal_temperature=inf", "network.anneal_temperature"),
    ("solver.displacement_tol=inf", "solver.displacement_tol"),
    ("solver.displacement_tol=1e-2", "solver.displacement_tol"),
    ("solver.residual_tol=1", "solver.residual_tol"),
    ("solver.critical_tolerance=0.5", "solver.critical_tolerance"),
    ("load.levels=[0.3, 0.30000001]", "load.levels"),
    ("load.levels=[0.3, 0.3]", "load.levels"),
    ("network.seed=-1", "network.seed"),
    ("network.fiber_length=2", "network.fiber_length"),
    ("network.generator='octave'", "network.generator"),
    ("network.lab_size=1e9", "network.lab_size"),
    ("network.lab_size=nan", "network.lab_size"),
    (("dynamics.time_step=1e-6", "solver.path='dynamic'"), "dynamics.time_step"),
    ("mechanisms.plasticity.enabled=3", "mechanisms.plasticity.enabled"),
    ("mechanisms.plasticity.yield_strain=0", "mechanisms.plasticity.yield_strain"),
    ("mechanisms.plasticity.hardening=-1", "mechanisms.plasticity.hardening"),
    ("mechanisms.plasticity.hardening=nan", "mechanisms.plasticity.hardening"),
    ("mechanisms.plasticity.bending=2", "mechanisms.plasticity.bending"),
    ("mechanisms.plasticity.yield_moment=0", "mechanisms.plasticity.yield_moment"),
    ("mechanisms.fusion.enabled=true", "mechanisms.fusion"),
    ("mechanisms=3", "mechanisms"),
    ("load.unload=true", "load.unload"),
    ("mechanisms.formation.capture_distance=0", "mechanisms.formation.capture_distance"),
    ("mechanisms.formation.max_angle=120", "mechanisms.formation.max_angle"),
    ("mechanisms.formation.link_stiffness=nan", "mechanisms.formation.link_stiffness"),
    ("mechanisms.formation.event_tolerance=0.5", "mechanisms.formation.event_tolerance"),
    ("mechanisms.rupture.critical_force=-1", "mechanisms.rupture.critical_force"),
    ("mechanisms.rupture.enabled=true", "mechanisms.rupture.enabled"),
    ("probe.strain=0", "probe.strain"),
    ("probe.strain=nan", "probe.strain"),
    (("probe.enabled=true", "inclusion.model='compliant'"), "probe.enabled"),
    ("load.program=spiral", "load.program"),
    ("load.cycles=0", "load.cycles"),
    ("load.train_level=1.5", "load.train_level"),
    (("load.program=cycles", "load.recovery=false"), "load.program"),
    (("load.program=cycles", "solver.path='dynamic'"), "load.program"),
    ("inclusion.centers=[]", "inclusion.centers"),
    ("inclusion.centers=[[0, 0], [0, 0]]", "inclusion.centers"),
    ("inclusion.centers=[[0, nan]]", "inclusion.centers"),
    ("inclusion.centers=[[0, 0, 0]]", "inclusion.centers"),
    ("inclusion.centers=[0, 0]", "inclusion.centers"),
    ("inclusion.centers=[[10.5, 0]]", "inclusion.centers"),          # leaves the domain
    ("inclusion.centers=[[-1, 0], [1.05, 0]]", "inclusion.centers"),  # overlap
    ("inclusion.models=['compliant']", "inclusion.models"),             # one inclusion
    ("mechanisms.rupture.applies_to=joints", "mechanisms.rupture.applies_to"),
    ("mechanisms.rupture.criterion=tresca", "mechanisms.rupture.criterion"),
    ("mechanisms.rupture.critical_moment=0", "mechanisms.rupture.critical_moment"),
    ("mechanisms.rupture.critical_shear=-1", "mechanisms.rupture.critical_shear"),
    ("probe.at=['virgin', 'loaded']", "probe.at"),
    ("probe.at=[]", "probe.at"),
    ("inclusion.levels=[[0.1]]", "inclusion.levels"),                   # one inclusion
    (("inclusion.centers=[[-2, 0], [2, 0]]", "load.levels=[0.1, 0.2]",
      "inclusion.levels=[[0.1, 0.2], [0.1]]"), "inclusion.levels"),     # too short
    (("inclusion.centers=[[-2, 0], [2, 0]]", "load.levels=[0.1]",
      "inclusion.levels=[[0.1], [1.0]]"), "inclusion.levels"),          # collapses
    (("inclusion.centers=[[-2, 0], [2, 0]]", "load.levels=[0.1]",
      "inclusion.levels=[[0], [0]]"), "inclusion.levels"),
    (("inclusion.centers=[[-2, 0], [2, 0]]", "load.levels=[0.1]",
      "inclusion.levels=[[0.1], [0.1]]", "inclusion.strain_ratios=[1, 1]"), "inclusion.levels"),
    (("inclusion.centers=[[-2, 0], [2, 0]]", "load.levels=[0.1]",
      "inclusion.levels=[[0.1], [0.1]]", "load.program=train_sweep"), "inclusion.levels"),
    (("inclusion.centers=[[-2, 0], [2, 0]]", "load.levels=[0.1]",
      "inclusion.levels=[[0.1], [0.1]]", "probe.enabled=true"), "probe.enabled"),
    (("inclusion.centers=[[-2, 0], [2, 0]]", "inclusion.models=['rigid']"), "inclusion.models"),
    (("inclusion.centers=[[-2, 0], [2, 0]]", "inclusion.models=['rigid', 'soft']"),
     "inclusion.models"),
    (("inclusion.centers=[[-2, 0], [2, 0]]", "inclusion.stiffness_ratios=[1e8, 0]"),
     "inclusion.stiffness_ratios"),
    (("inclusion.centers=[[-2, 0], [2, 0]]", "inclusion.stiffness_ratios=[1e8]"),
     "inclusion.stiffness_ratios"),
    (("inclusion.centers=[[-2, 0], [2, 0]]", "inclusion.models=['rigid', 'compliant']",
      "probe.enabled=true"), "probe.enabled"),
    ("load.contract_order=listed", "load.contract_order"),            # one inclusion
    ("inclusion.strain_ratios=[1, 0]", "inclusion.strain_ratios"),     # one inclusion
    ("inclusion.diameters=[2, 1]", "inclusion.diameters"),             # one inclusion
    (("inclusion.centers=[[-3, 0], [3, 0]]", "inclusion.diameters=[2, 0]"),
     "inclusion.diameters"),
    (("inclusion.centers=[[-3, 0], [3, 0]]", "inclusion.diameters=[2, 2, 2]"),
     "inclusion.diameters"),
    (("inclusion.centers=[[-3, 0], [3, 0]]", "inclusion.diameters=[2, 9.9]"),
     "inclusion.centers"),                                            # they overlap
    (("inclusion.centers=[[-2, 0], [2, 0]]", "inclusion.strain_ratios=[1.5, 1]"),
     "inclusion.strain_ratios"),
    ("load.recover_order=sideways", "load.recover_order"),
    (("inclusion.centers=[[-2, 0], [2, 0]]", "load.recover_order=listed",
      "load.program=cycles"), "load.recover_order"),
])
def test_values_out_of_range(tmp_path, override, key):
    sets = sum((["--set", o] for o in ([override] if isinstance(override, str)
                                          else override)), [])
    refused(cli_in_process("run", PAPER, *sets, "--out", tmp_path / "o"), f"'{key}'")
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("override,key", [("network.domain_size=inf", "network.domain_size"),
                                          ("load.recover_order=sideways", "load.recover_order")])
def test_a_value_out_of_range_in_a_real_process(tmp_path, override, key):
    refused(cli("run", PAPER, "--set", override, "--out", tmp_path / "o"), f"'{key}'")
    assert not (tmp_path / "o").exists()


def test_run_larger_than_the_machine_is_refused_with_its_estimate(tmp_path):
    line = refused(cli("run", PAPER, "--set", "network.domain_size=400",
                       "--set", "network.density=20", "--out", tmp_path / "o"),
                   "network.domain_size", "memory")
    assert "dofs" in line


# -- output directories ----------------------------------------------------------------------
@pytest.mark.parametrize("command", ["run", "network", "study"])
def test_out_is_a_file_or_under_one(tmp_path, command):
    f = tmp_path / "file"
    f.write_text("x")
    refused(cli(command, PAPER, *SMALL, "--out", f), str(f), "not a directory")
    refused(cli(command, PAPER, *SMALL, "--out", f / "sub"), str(f / "sub"), "cannot write")
    assert f.read_text() == "x"


def _mount_tmpfs(path, options):
    path.mkdir()
    p = subprocess.run(["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(path)],
                       capture_output=True)
    if p.returncode != 0:
        pytest.skip("cannot mount a tmpfs here (needs root)")


@pytest.fixture
def tmpfs(tmp_path):
    """tmpfs(options) -> a directory with a small tmpfs mounted on it (unmounted after)."""
    mounted = []

    def mount(options):
        d = tmp_path / f"tmpfs{len(mounted)}"
        _mount_tmpfs(d, options)
        mounted.append(d)
        return d
    yield mount
    for d in mounted:
        subprocess.run(["umount", str(d)])


@pytest.mark.parametrize("command", ["run", "network", "study"])
@pytest.mark.faults
def test_out_read_only(tmpfs, command):
    readonly_dir = tmpfs("ro,size=1m")
    refused(cli(command, PAPER, *SMALL, "--out", readonly_dir / "o"), str(readonly_dir / "o"),
            "Read-only")


@pytest.mark.faults
def test_too_little_disk_is_refused_before_the_run(tmpfs):
    out = tmpfs("size=2m") / "o"
    refused(cli("run", PAPER, "--set", "network.domain_size=8",
                "--set", "load.levels=[0.2, 0.4]", "--out", out), str(out), "free")
    assert not (out / "run.json").exists()


@pytest.mark.slow
@pytest.mark.parametrize("size", ["300k", "2m"])      # fills in the XDMF / in a state file
@pytest.mark.faults
def test_disk_that_fills_during_the_run(tmpfs, size):
    # the estimate is bypassed, so the disk really fills: one line (no HDF5 diagnostics),
    # and nothing half-written is left to be read back
    disk = tmpfs(f"size={size}")
    script = ("import sys; from fenics_fiber import cli; "
              "from fenics_fiber.experiment import budget; "
              "budget.check = lambda *a, **k: None; sys.exit(cli.main(sys.argv[1:]))")
    out = disk / "o"
    p = subprocess.run([sys.executable, "-c", script, "run", PAPER,
                        "--set", "network.domain_size=8", "--set", "load.levels=[0.2, 0.4]",
                        "--out", str(out)], capture_output=True, text=True, cwd=ROOT)
    refused(p, "No space left on device", "rerun", running=True)
    assert not list(out.rglob("*.tmp*"))
    assert not (out / "results.json").exists()


# -- figures and study directories -------------------------------------------------------------
def test_figures_on_what_is_not_a_study(tmp_path):
    refused(cli_in_process("figures", tmp_path / "missing"), "missing", "not a directory")
    refused(cli_in_process("figures", tmp_path), str(tmp_path), "no study.json")
    f = tmp_path / "file"
    f.write_text("x")
    refused(cli_in_process("figures", f), str(f), "not a directory")
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    (run_dir / "results.json").write_text("{}")
    refused(cli_in_process("figures", run_dir), "single run")
    assert not (run_dir / "figures").exists() and not (tmp_path / "figures").exists()


def test_figures_on_a_damaged_or_foreign_study_json(tmp_path):
    (tmp_path / "study.json").write_text('{"format": "fenics_fiber.study/1", "lev')
    refused(cli_in_process("figures", tmp_path), "study.json", "not complete JSON")
    (tmp_path / "study.json").write_text(json.dumps({"format": "something/else", "r": []}))
    refused(cli_in_process("figures", tmp_path), "study.json", "no checksum")
    write_json(tmp_path / "study.json", {"format": "something/else"})
    refused(cli_in_process("figures", tmp_path), "study.json", "not a fenics_fiber.study/1")
    doc = json.loads((tmp_path / "study.json").read_text())
    doc["format"] = "fenics_fiber.study/1"          # edited by hand: the checksum fails
    (tmp_path / "study.json").write_text(json.dumps(doc))
    refused(cli_in_process("figures", tmp_path), "study.json", "checksum")
    assert not (tmp_path / "figures").exists()


def test_figures_of_a_study_with_no_finished_seed(tmp_path):
    write_json(tmp_path / "study.json", {"format": "fenics_fiber.study/1",
                                         "completed_seeds": [], "levels": [], "r": []})
    refused(cli_in_process("figures", tmp_path), "no seed", "nothing to draw")
    assert not (tmp_path / "figures").exists()


STUDY_SCRIPTS = {"cycles_table": [], "link_counts": [], "probe_table": [], "readout_table": [],
                 "reproduction_table": ["label="], "two_inclusions": ["table"]}


@pytest.mark.parametrize("script", sorted(STUDY_SCRIPTS))
def test_study_scripts_on_what_is_not_a_study(tmp_path, script):
    def table(d):
        args = STUDY_SCRIPTS[script]
        where = [args[0] + str(d)] if args and args[0].endswith("=") else [*args, str(d)]
        return subprocess.run([sys.executable, str(ROOT / "studies" / f"{script}.py"), *where],
                              capture_output=True, text=True, cwd=ROOT)
    refused(table(tmp_path / "missing"), "missing", prog=script)
    if script == "two_inclusions":                   # a folder of studies, not one
        refused(table(tmp_path), "no finished two-inclusion studies", prog=script)
        assert not (tmp_path / "table.json").exists()
        return
    (tmp_path / "study.json").write_text('{"format": "fenics_fiber.study/1", "lev')
    refused(table(tmp_path), "study.json", prog=script)


def test_memory_plots_checks_both_runs_before_drawing(tmp_path):
    def plots(*dirs):
        return subprocess.run([sys.executable, str(ROOT / "studies" / "memory_plots.py"),
                               *map(str, dirs), "--out", str(tmp_path)],
                              capture_output=True, text=True, cwd=ROOT)
    refused(plots(tmp_path / "a", tmp_path / "b"), "no branch records", prog="memory_plots")
    assert not list(tmp_path.glob("*.png"))


@pytest.mark.parametrize("kind", ["empty", "run"])
def test_metrics_only_where_there_is_no_study(tmp_path, kind):
    if kind == "run":
        (tmp_path / "results.json").write_text("{}")
    refused(cli("study", PAPER, "--metrics-only", "--out", tmp_path), str(tmp_path),
            "--metrics-only")
    assert not (tmp_path / "study.json").exists()


# -- network files -------------------------------------------------------------------------------
GOOD = {"format": "fenics_fiber.network/1", "nodes": [[0, 0], [1, 0], [2, 0], [3, 1]],
        "segments": [[0, 1], [1, 2], [2, 3]], "domain_size": 8.0}


@pytest.mark.parametrize("content,words", [
    ("not json at all", "not a readable JSON"),
    ("", "not a readable JSON"),
    ("[1, 2, 3]", "not a fenics_fiber.network/1"),
    ('"a string"', "not a fenics_fiber.network/1"),
    (dict(GOOD, format=None), "not a fenics_fiber.network/1"),
    ({k: v for k, v in GOOD.items() if k != "segments"}, "has no 'segments'"),
    (dict(GOOD, nodes=[[0, 0, 0], [1, 0, 0]]), "list of pairs"),
    (dict(GOOD, segments=[[0, 1], [1, 9]]), "node indices 0..3"),
    (dict(GOOD, segments=[[0, 1], [-1, 2]]), "node indices 0..3"),
    (dict(GOOD, segments=[[0, 0.5], [1, 2]]), "integers"),
    (dict(GOOD, segments=[[0, 1], [2, 2]]), "self-loop"),
    (dict(GOOD, nodes=[[0, 0], [float("nan"), 0], [2, 0], [3, 1]]), "non-finite"),
    (dict(GOOD, domain_size=-5), "domain_size"),
    (dict(GOOD, attachment=[0.5]), "attachment"),
    (dict(GOOD, nodes=[["0", "0"], ["1", "0"], ["2", "0"], ["3", "1"]]), "pairs of numbers"),
    (dict(GOOD, nodes=[[0, 0], [1, 0], [2, 0], [3, 1], [3, 3]], attachment=[4]),
     "on no segment, first nodes[4] (an attachment node)"),
    (dict(GOOD, nodes=GOOD["nodes"] + [[-3, -3], [-3, -2]], segments=GOOD["segments"] + [[4, 5]],
          attachment=[0]), "1 cluster(s) without an attachment node"),
    (dict(GOOD, segments=[], attachment=[0]), "no segment"),
    (dict(GOOD, nodes=[[0, 0], [1, 0]], segments=[[0, 1]]),
     "no segment of this network is left outside"),
])
def test_bad_network_file(tmp_path, content, words):
    path = tmp_path / "net.geom.json"
    path.write_text(content if isinstance(content, str) else json.dumps(content))
    out = tmp_path / "o"
    refused(cli_in_process("run", PAPER, "--set", f"network.file='{path}'", "--out", out),
            str(path), words)
    assert not (out / "run.json").exists()


def test_a_bad_network_file_in_a_real_process(tmp_path):
    path = tmp_path / "net.geom.json"
    path.write_text(json.dumps(dict(GOOD, segments=[[0, 1], [2, 2]])))
    refused(cli("run", PAPER, "--set", f"network.file='{path}'", "--out", tmp_path / "o"),
            str(path), "self-loop")


@pytest.mark.mpi
def test_a_beam_on_several_mpi_ranks_is_one_line_not_a_traceback(tmp_path):
    p = subprocess.run([*mpirun(2), sys.executable, "-m", "fenics_fiber.cli", "run",
                        str(SCENES / "cantilever.toml"), "--out", str(tmp_path / "o")],
                       capture_output=True, text=True, cwd=ROOT, env=ENV_BEFORE_MPI,
                       timeout=300)
    ours = [line for line in p.stderr.splitlines() if line.startswith("fenics-fiber:")]
    assert p.returncode != 0 and "Traceback" not in p.stderr
    assert len(ours) == 1 and "one MPI rank, not 2" in ours[0], p.stderr[-1500:]
    assert not (tmp_path / "o").exists()
