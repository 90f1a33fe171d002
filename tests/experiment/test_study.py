"""The ensemble on a small network (8 L_f): metrics from saved states, serial = MPI, resume,
and figures drawn from the study's files alone."""
import json
import re
import shutil
import subprocess
import sys

import numpy as np
import pytest
from conftest import ENV_BEFORE_MPI, ROOT, SCENES, mpirun

pytestmark = pytest.mark.network

SMALL = ["network.domain_size=8", "output.xdmf=false", "load.levels=[0.2, 0.4]",
         "study.seeds=[1, 2]"]
CLI = [sys.executable, "-m", "fenics_fiber.cli"]


def study(out, *extra, mpi=0):
    args = CLI + ["study", str(SCENES / "paper.toml"), "--out", str(out)]
    for o in SMALL + list(extra):
        args += ["--set", o]
    if mpi:
        args = mpirun(mpi) + args
    # this process is an MPI singleton: the OMPI_/PMIX_ variables it added would confuse a
    # child mpirun, so children get the environment from before MPI started
    return subprocess.run(args, capture_output=True, text=True, cwd=ROOT, timeout=900,
                          env=ENV_BEFORE_MPI)


@pytest.fixture(scope="module")
def serial(tmp_path_factory):
    out = tmp_path_factory.mktemp("study") / "serial"
    r = study(out)
    assert r.returncode == 0, r.stderr[-2000:]
    return out, r


def numbers(doc):
    """Every number of a study.json's levels, flattened in a fixed order."""
    flat = []

    def walk(x):
        if isinstance(x, dict):
            for k in sorted(x):
                walk(x[k])
        elif isinstance(x, list):
            for v in x:
                walk(v)
        elif isinstance(x, (int, float)) and not isinstance(x, bool):
            flat.append(float(x))
    walk(doc["levels"])
    return np.array(flat)


def test_study_json_has_mean_and_sem_over_seeds(serial):
    out, _ = serial
    doc = json.loads((out / "study.json").read_text())
    assert doc["format"] == "fenics_fiber.study/1"
    assert doc["completed_seeds"] == [1, 2]
    lv = doc["levels"][1]
    assert lv["level"] == 0.4 and lv["n_seeds"] == {"contracted": 2, "recovered": 2}
    per_seed = [json.loads((out / f"seed_{s}" / "metrics.json").read_text())["levels"][1]
                for s in (1, 2)]
    vals = [p["contracted"]["psi1"]["region_total"]["2.0"] for p in per_seed]
    stat = lv["contracted"]["psi1"]["region_total"]["2.0"]
    assert stat["mean"] == pytest.approx(np.mean(vals))
    assert stat["sem"] == pytest.approx(np.std(vals, ddof=1) / np.sqrt(2))
    assert stat["n"] == 2
    assert len(lv["contracted"]["psi1"]["profile"]["mean"]) == len(doc["r"])
    # the contraction makes defects near the inclusion; the recovery path starts at the level
    assert stat["mean"] > 1e-3
    assert lv["recovery_path"][0]["eps_r"] == pytest.approx(0.4)
    assert lv["recovery_path"][-1]["eps_r"] == pytest.approx(0.0)


def test_metrics_agree_with_the_run_observables(serial):
    """xi(2 L_f) of the contracted state from the saved state = the run's excess_length_2Lf
    (computed in the solver process at that state)."""
    out, _ = serial
    res = json.loads((out / "seed_1" / "results.json").read_text())
    met = json.loads((out / "seed_1" / "metrics.json").read_text())
    s = next(s for s in res["states"] if s["phase"] == "contraction"
             and abs(s["eps_r"] - 0.4) < 1e-9)
    row = met["levels"][1]["contracted"]
    assert row["psi1"]["region_total"]["2.0"] == pytest.approx(s["excess_length_2Lf"],
                                                               rel=1e-9, abs=1e-12)
    assert row["tension_fraction"]["2.0"] == pytest.approx(s["tension_fraction_2Lf"])


def test_rerun_skips_finished_seeds(serial):
    out, _ = serial
    before = (out / "seed_1" / "results.json").stat().st_mtime_ns
    r = study(out)
    assert r.returncode == 0
    assert r.stdout.count("finished earlier, skipped") == 2
    assert (out / "seed_1" / "results.json").stat().st_mtime_ns == before


@pytest.mark.skipif(shutil.which("mpirun") is None, reason="no mpirun on this system")
@pytest.mark.mpi
def test_mpi_two_ranks_give_the_serial_numbers(serial, tmp_path):
    out, _ = serial
    r = study(tmp_path / "mpi", mpi=2)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    assert "[rank 1]" in r.stdout
    a = json.loads((out / "study.json").read_text())
    b = json.loads((tmp_path / "mpi" / "study.json").read_text())
    assert b["timing"]["ranks"] == 2
    np.testing.assert_allclose(numbers(b), numbers(a), rtol=1e-9, atol=1e-14)
    for seed in (1, 2):       # the seed's run lists every branch computed, as one rank's
        inv = json.loads((tmp_path / "mpi" / f"seed_{seed}" / "results.json").read_text())[
            "invocations"][-1]
        assert inv["computed"] == ["contraction", "recovery_0.2000", "recovery_0.4000"]
        assert inv["reused"] == inv["resumed"] == []


def ranks_of_branches(stdout: str) -> dict:
    """{seed: {branch: the rank that solved it}} from a study's progress lines."""
    ran = {}
    for line in stdout.splitlines():
        m = re.match(r"\[rank (\d)\] seed (\d): (contraction|recovery_[\d.]+): \d+ steps",
                     line)
        if m:
            ran.setdefault(int(m[2]), {})[m[3]] = int(m[1])
    return ran


@pytest.mark.skipif(shutil.which("mpirun") is None, reason="no mpirun on this system")
@pytest.mark.mpi
def test_one_seed_on_two_ranks_is_split_into_its_branches(serial, tmp_path):
    # the other rank waits for the contraction, then both take recoveries
    r = study(tmp_path / "one", "study.seeds=[1]", mpi=2)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    ran = ranks_of_branches(r.stdout)[1]
    assert set(ran) == {"contraction", "recovery_0.2000", "recovery_0.4000"}
    assert len(set(ran.values())) == 2
    a = json.loads((serial[0] / "seed_1" / "results.json").read_text())
    b = json.loads((tmp_path / "one" / "seed_1" / "results.json").read_text())
    assert [{k: v for k, v in s.items() if k != "state_sha256"} for s in a["states"]] == \
        [{k: v for k, v in s.items() if k != "state_sha256"} for s in b["states"]]


def test_figures_from_the_study_files(serial, tmp_path):
    out, _ = serial
    copy = tmp_path / "copy"                       # no solver state needed: files only
    shutil.copytree(out, copy)
    r = subprocess.run(CLI + ["figures", str(copy)], capture_output=True, text=True, cwd=ROOT,
                       timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    names = {p.stem for p in (copy / "figures").glob("*.png")}
    for fig in ("fig2c_psi1", "fig3c_dpsi", "fig3d_psi2", "fig4c_dSdr", "fig4i_tension_recovery",
                "fig4j_dpsi_recovery", "fig5_gradient_vs_defects", "fig6b_xi", "fig6c_chi",
                "fig6d_k", "fig6g_k_vs_tension", "fig6h_k_vs_chi", "figS1c_rho", "figS1d_k",
                "figS2a_psi1", "figS3c_S", "figS3d_dSdr", "figS6d_k_vs_xi",
                "figS6e_tension_vs_k", "fig4d_tension_map", "fig4ab_zones"):
        assert fig in names
    assert len(list((copy / "figures").glob("*.pdf"))) == len(names)
    # the plotted values are found (region keys contain dots: '2.0')
    from fenics_fiber.analysis.figures import Study
    st = Study(copy)
    top = st.levels[-1]
    # the recovered chi is round-off, so its ratio is undefined, not a number
    assert st.get(top, "recovered.chi_normalised.2.0") is None
    for path in ("recovered.chi.2.0", "recovered.psi2.region_total.0.5",
                 "contracted.dSdr_r.2.0", "recovered.rho.1.0", "contracted.psi1.profile"):
        assert st.get(top, path) is not None, path
    assert st.get(top, "recovered.no_such_metric.2.0") is None
    # the footer names the mechanisms that made the numbers (none here; plasticity if on)
    assert "plasticity" not in st.footer()
    st.doc["scene"]["mechanisms.plasticity"].update(enabled=True, yield_strain=0.005)
    assert "plasticity eps_y 0.005, H/EA 0.1, tension only" in st.footer()


def test_sigterm_while_drawing_figures_ends_in_one_line(serial, tmp_path, monkeypatch, capsys):
    import os
    import signal
    import time

    from fenics_fiber import cli
    from fenics_fiber.analysis import figures
    out, _ = serial
    copy = tmp_path / "copy"
    shutil.copytree(out, copy)

    def terminated_while_drawing(study_dir):
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(30)                 # the handler raises here
        raise AssertionError("SIGTERM was not handled")
    monkeypatch.setattr(figures, "draw_all", terminated_while_drawing)
    before = signal.getsignal(signal.SIGTERM)
    assert cli.main(["figures", str(copy)]) == 143
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["fenics-fiber: terminated (SIGTERM); rerun the same command to resume"]
    assert (copy / ".fenics_fiber.lock").read_text() == ""          # released
    assert signal.getsignal(signal.SIGTERM) is before               # restored


def test_a_failing_seed_is_reported_and_the_others_finish(tmp_path, monkeypatch):
    """A seed whose run crashes is listed in study.json with its error; the other seed's
    metrics are aggregated; the command's summary names the failed seed."""
    from fenics_fiber import load_scene
    from fenics_fiber.experiment import network_program as network_run
    from fenics_fiber.experiment import study as study_mod
    real = network_run.run

    def crash_seed_2(sc, out, *a, **k):
        if sc.network.seed == 2:
            raise RuntimeError("injected failure")
        return real(sc, out, *a, **k)
    monkeypatch.setattr(network_run, "run", crash_seed_2)
    sc = load_scene(SCENES / "paper.toml", SMALL + ["load.levels=[0.2]"])
    lines = []
    doc = study_mod.run_study(sc, tmp_path / "fail", progress=lines.append)
    assert doc["seeds"]["2"]["status"] == "failed"
    assert "injected failure" in doc["seeds"]["2"]["error"]["message"]
    assert doc["seeds"]["1"]["status"] == "complete" and doc["completed_seeds"] == [1]
    assert doc["levels"][0]["n_seeds"]["recovered"] == 1
    assert any("seed 2: FAILED" in line for line in lines)


def _state_of(copy, seed, phase):
    doc = json.loads((copy / f"seed_{seed}" / "results.json").read_text())
    return next(s for s in doc["states"] if s["phase"] == phase and s["eps_r"] > 0)


def test_figures_refuse_a_missing_state_before_drawing(serial, tmp_path):
    out, _ = serial
    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    gone = _state_of(copy, 1, "contraction")["state_file"]
    (copy / "seed_1" / gone).unlink()
    r = subprocess.run(CLI + ["figures", str(copy)], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 2 and gone in r.stderr and "missing" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr
    assert not (copy / "figures").exists()


def test_metrics_only_names_a_damaged_state_and_keeps_no_stale_metrics(serial, tmp_path):
    out, _ = serial
    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    victim = copy / "seed_2" / _state_of(copy, 2, "recovery")["state_file"]
    victim.write_bytes(victim.read_bytes()[:-100])
    r = subprocess.run(CLI + ["study", str(SCENES / "paper.toml"), "--metrics-only", "--out",
                              str(copy)] + sum((["--set", o] for o in SMALL), []),
                       capture_output=True, text=True, cwd=ROOT, env=ENV_BEFORE_MPI)
    assert r.returncode == 3 and str(victim.relative_to(copy / "seed_2")) in r.stdout
    assert "FAILED seeds: 2" in r.stdout and "Traceback" not in r.stdout + r.stderr
    assert not (copy / "seed_2" / "metrics.json").exists()
    doc = json.loads((copy / "study.json").read_text())
    assert doc["completed_seeds"] == [1]
    # the rerun recomputes the damaged branch from its last good mark: the same numbers again
    r = study(copy)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    np.testing.assert_array_equal(numbers(json.loads((copy / "study.json").read_text())),
                                  numbers(json.loads((out / "study.json").read_text())))


def test_truncated_seed_results_are_rerun_from_the_branches(serial, tmp_path):
    out, _ = serial
    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    res = copy / "seed_1" / "results.json"
    res.write_text(res.read_text()[:1000])
    before = len(json.loads((copy / "study.json").read_text())["invocations"])
    r = study(copy)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    assert "seed 1: contraction: finished earlier, reused" in r.stdout
    assert "seed 2: finished earlier, skipped" in r.stdout
    a = json.loads((copy / "study.json").read_text())
    np.testing.assert_array_equal(numbers(a), numbers(json.loads((out / "study.json")
                                                                 .read_text())))
    assert len(a["invocations"]) == before + 1           # each invocation listed


@pytest.mark.slow
@pytest.mark.parametrize("program", ["cycles", "train_sweep"])
def test_a_study_of_a_load_program_aggregates_and_draws_it(tmp_path, program):
    out = tmp_path / program
    extra = ["load.program=" + program, "load.cycles=2", "load.train_level=0.2",
             "mechanisms.plasticity.enabled=true", "mechanisms.plasticity.yield_strain=0.002",
             "probe.enabled=true"]
    r = study(out, *extra)
    assert r.returncode == 0, r.stderr[-2000:]
    doc = json.loads((out / "study.json").read_text())
    seeds = [json.loads((out / f"seed_{s}" / "metrics.json").read_text()) for s in (1, 2)]
    if program == "cycles":
        (cycle,) = doc["cycles"]
        got = cycle["levels"][1]["recovered"]["psi2"]["region_total"]["2.0"]
        want = [m["cycles"][0]["levels"][1]["recovered"]["psi2"]["region_total"]["2.0"]
                for m in seeds]
    else:
        assert [e["level"] for e in doc["readout"]["sweep"]] == [0.2, 0.4]
        got = doc["readout"]["sweep"][1]["xi"]["2.0"]
        want = [m["readout"]["sweep"][1]["xi"]["2.0"] for m in seeds]
        assert doc["readout"]["sweep"][1]["n_seeds"] == 2
    assert got["mean"] == pytest.approx(np.mean(want), rel=1e-12)
    assert got["sem"] == pytest.approx(np.std(want, ddof=1) / np.sqrt(2), rel=1e-9)
    runs = [json.loads((out / f"seed_{s}" / "results.json").read_text())["probes"]
            for s in (1, 2)]
    assert len(doc["probes"]) == len(runs[0])          # one group per probed state
    last = runs[0][-1]
    group = next(g for g in doc["probes"] if all(g[k] == last.get(k) for k in
                                                  ("at", "level", "stage", "cycle")))
    assert group["n_seeds"] == 2
    assert group["stiffness"]["mean"] == pytest.approx(
        np.mean([r[-1]["stiffness"] for r in runs]), rel=1e-12)
    r = subprocess.run(CLI + ["figures", str(out)], capture_output=True, text=True, cwd=ROOT,
                       timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    name = "cycles_xi" if program == "cycles" else "train_sweep_readout"
    assert (out / "figures" / f"{name}.png").exists()
    # the recovered probe stiffness: of the first cycle's recoveries; train_sweep has none
    # outside its stages
    assert (out / "figures" / "probe_stiffness_recovered.png").exists() == (program == "cycles")
