"""Property-based fuzzing (hypothesis) of everything a user gives: scene values drawn from the
schema itself (tests/fuzz/strategies.py), mutated network files and mutated .mat/.inp imports.

- small valid scenes (beams; networks of at most 5 L_f with at most 2 levels, every mechanism,
  program, inclusion model and path) exit 0 or 3; every state's certificate is what its
  numbers say, and no saved array holds a non-finite number;
- invalid values and unknown keys exit 2 with one line naming the key;
- mutated network files, .mat and .inp files are used, or refused in one line naming the file.

Derandomised, with the example counts below (the suite's budget); `make fuzz` runs the long
campaign (FENICS_FIBER_FUZZ=campaign, counts from FENICS_FIBER_FUZZ_VALID and _INVALID, and
the tallies into FENICS_FIBER_FUZZ_REPORT).
"""
from __future__ import annotations

import contextlib
import io
import json
import os
import signal
import tempfile
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from conftest import ROOT, SCENES
from hypothesis import HealthCheck, Phase, given, reject, settings
from hypothesis import strategies as st
from strategies import KEYS, invalid_value, small_scene, toml, valid_value

from fenics_fiber import cli
from fenics_fiber import load_scene
from fenics_fiber import scene as scene_mod
from fenics_fiber.errors import FenicsFiberError

CAMPAIGN = os.environ.get("FENICS_FIBER_FUZZ") == "campaign"
N_VALID = int(os.environ.get("FENICS_FIBER_FUZZ_VALID", 60))
N_INVALID = int(os.environ.get("FENICS_FIBER_FUZZ_INVALID", 500))
N_FILES = int(os.environ.get("FENICS_FIBER_FUZZ_FILES", 60))
LIMIT_S = int(os.environ.get("FENICS_FIBER_FUZZ_LIMIT", 60))   # one valid scene's wall time
PROFILE = settings(derandomize=not CAMPAIGN, deadline=None, database=None, print_blob=True,
                   suppress_health_check=list(HealthCheck),
                   phases=[Phase.explicit, Phase.generate])   # a failure is printed unshrunk
GENERATOR_REFUSALS = ("fenics-fiber: error: scene key 'network",     # what cannot be made
                      "fenics-fiber: error: scene key 'inclusion.")   # or attached
LAB = ROOT / "tests" / "data" / "lab-networks"
REFERENCE = ROOT / "meshes" / "reference-8Lf.geom.json"


class OverTime(KeyboardInterrupt):
    """A valid scene's run took longer than LIMIT_S: stopped as Ctrl-C stops it (exit 130)."""


def _over_time(signum, frame):
    raise OverTime()


def command(*args) -> tuple[int, list[str]]:
    """cli.main(args) in this process: (exit status, its stderr lines)."""
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        rc = cli.main([str(a) for a in args])
    return rc, err.getvalue().strip().splitlines()


def report(name: str, tally: dict):
    """The campaign's tallies, appended to FENICS_FIBER_FUZZ_REPORT (JSON lines)."""
    path = os.environ.get("FENICS_FIBER_FUZZ_REPORT")
    if path:
        with open(path, "a") as f:
            f.write(json.dumps({"test": name, **tally}) + "\n")


def progress(name: str, tally: dict):
    """A long campaign's tallies so far, to FENICS_FIBER_FUZZ_REPORT.progress (overwritten)."""
    path = os.environ.get("FENICS_FIBER_FUZZ_REPORT")
    if path:
        Path(path + ".progress").write_text(json.dumps({"test": name, **tally}) + "\n")


def check_certificates(doc: dict):
    """A state is certified exactly when its numbers meet the tolerances, stable when also
    no eigenvalue is negative, flagged when not stable."""
    tol = doc["scene"]["solver"]
    for s in doc["states"]:
        assert s["energy"] is not None and s["residual"] is not None   # null: non-finite
        if tol["stability"]:            # null: a tangent whose factors are not finite
            nc = s["newton_correction"]
            assert s["certified"] == (nc is not None and nc <= tol["displacement_tol"])
        else:
            assert s["certified"] == (s["residual"] <= tol["residual_tol"]
                                      * max(s["residual_scale"], 1e-300))
        if s["stable"] is not None:
            assert s["stable"] == (s["certified"] and s["negative_eigenvalues"] == 0)
        if "flagged" in s:
            assert s["flagged"] == (not s["stable"] if s["stable"] is not None
                                    else not s["certified"])


def check_finite(out: Path):
    """Every saved array (states, fibers) and every XDMF dataset is finite."""
    for path in out.rglob("*.npz"):
        with np.load(path) as f:
            for k in f.files:
                if f[k].dtype.kind == "f":
                    assert np.isfinite(f[k]).all(), (path, k)
    for path in out.rglob("*.h5"):
        import h5py
        with h5py.File(path) as h5:
            def visit(name, obj):
                if isinstance(obj, h5py.Dataset) and obj.dtype.kind == "f":
                    assert np.isfinite(obj[()]).all(), (path, name)
            h5.visititems(visit)


# the host's 60 valid scenes take ~4 min (slow: make test runs them on the host only); the
# other release's root fuzzes a few (FENICS_FIBER_FUZZ_VALID=8), which are not slow
VALID_TIER = pytest.mark.slow if N_VALID > 10 else pytest.mark.network


@VALID_TIER
def test_valid_small_scenes_solve_or_stop_with_their_states():
    tally = Counter()

    @settings(PROFILE, max_examples=N_VALID)
    @given(kind=st.sampled_from(["beam", "network", "network"]), data=st.data())
    def one(kind, data):
        sets = data.draw(small_scene(kind))
        base = SCENES / ("paper.toml" if kind == "network" else "cantilever.toml")
        try:
            scene_mod.load(base, sets)
        except scene_mod.SceneError:
            tally["refused by a rule between keys"] += 1
            reject()
        with tempfile.TemporaryDirectory() as d:
            signal.signal(signal.SIGALRM, _over_time)
            signal.alarm(LIMIT_S)
            try:
                rc, err = command("run", base, *sum((["--set", s] for s in sets), []),
                                  "--out", d)
            finally:
                signal.alarm(0)
            assert not any("Traceback" in line or "internal error" in line for line in err)
            if rc == 130:           # stopped at the time limit: tallied, not counted as solved
                tally["stopped at the time limit"] += 1
                reject()
            if rc == 2:             # the generator could not make this network: said so
                assert len(err) == 1 and err[0].startswith(GENERATOR_REFUSALS), err
                tally["network the generator refused"] += 1
                reject()
            assert rc in (0, 3), err
            tally[f"{kind} exit {rc}"] += 1
            from fenics_fiber.io.files import read_json
            doc = read_json(Path(d) / "results.json")
            check_certificates(doc)
            check_finite(Path(d))
            tally["states"] += len(doc["states"])
            tally["flagged states"] += sum(not s["certified"] or s["stable"] is False
                                           for s in doc["states"])
            progress("valid", tally)
    one()
    report("valid", dict(tally))
    assert sum(v for k, v in tally.items() if " exit " in k) >= N_VALID, dict(tally)


UNKNOWN = st.one_of(
    st.tuples(st.sampled_from(sorted({k.rsplit(".", 1)[0] for k in KEYS})),
              st.from_regex(r"[a-z_]{1,12}", fullmatch=True)).map(lambda t: ".".join(t))
    .filter(lambda k: k not in KEYS),
    st.from_regex(r"[a-z]{1,8}\.[a-z_]{1,8}", fullmatch=True)
    .filter(lambda k: k.split(".")[0] not in {s.split(".")[0] for s in KEYS}))


def test_invalid_values_and_unknown_keys_are_one_line_naming_the_key():
    tally = Counter()

    @settings(PROFILE, max_examples=N_INVALID)
    @given(data=st.data(), base=st.sampled_from(["cantilever", "paper"]))
    def one(data, base):
        if data.draw(st.integers(0, 9)) == 0:
            key, value = data.draw(UNKNOWN), data.draw(st.sampled_from([1, "x", [1.0], True]))
        else:
            key = data.draw(st.sampled_from(sorted(KEYS)))
            value = data.draw(invalid_value(key))
        rc, err = command("run", SCENES / f"{base}.toml", "--set", f"{key}={toml(value)}",
                          "--out", "/nonexistent/never-written")
        assert rc == 2 and len(err) == 1, (key, value, err)
        named = key if key in KEYS else key.split(".")[0]
        assert err[0].startswith("fenics-fiber: error:") and named in err[0], (key, err)
        tally["refused"] += 1
    one()
    report("invalid", dict(tally))
    assert tally["refused"] >= N_INVALID


def test_valid_values_of_every_key_pass_the_schema_alone():
    """Each key's valid strategy is valid: the fuzzing of valid scenes starts from them."""
    @settings(PROFILE, max_examples=200)
    @given(data=st.data())
    def one(data):
        key = data.draw(st.sampled_from(sorted(KEYS)))
        value = data.draw(valid_value(key))
        sec, name = key.rsplit(".", 1)
        scene_mod._check(key, KEYS[key], value)
        assert scene_mod.parse_override(f"{key}={toml(value)}") == (key, value) or \
            isinstance(value, str)
    one()


JSON = st.recursive(st.none() | st.booleans() | st.integers(-10, 10**6) |
                    st.floats(allow_nan=False) | st.text(max_size=5),
                    lambda inner: st.lists(inner, max_size=3) |
                    st.dictionaries(st.text(max_size=5), inner, max_size=3), max_leaves=6)


@st.composite
def mutated_network(draw) -> bytes:
    """The reference network file with one structural or byte-level change."""
    text = REFERENCE.read_text()
    how = draw(st.sampled_from(["value", "delete", "truncate", "bytes", "row"]))
    if how in ("truncate", "bytes"):
        data = bytearray(text.encode())
        i = draw(st.integers(0, len(data) - 1))
        if how == "truncate":
            return bytes(data[:i])
        data[i] = draw(st.integers(0, 255))
        return bytes(data)
    doc = json.loads(text)
    key = draw(st.sampled_from(sorted(doc)))
    if how == "delete":
        del doc[key]
    elif how == "row" and isinstance(doc[key], list) and doc[key]:
        i = draw(st.integers(0, len(doc[key]) - 1))
        doc[key][i] = draw(JSON)
    else:
        doc[key] = draw(JSON)
    return json.dumps(doc).encode()


def test_mutated_network_files_run_or_are_refused_naming_the_file():
    tally = Counter()

    @settings(PROFILE, max_examples=N_FILES)
    @given(content=mutated_network())
    def one(content):
        with tempfile.TemporaryDirectory() as d:
            path = Path(d) / "net.geom.json"
            path.write_bytes(content)
            sets = [f"network.file={toml(str(path))}", "load.levels=[0.1]",
                    "output.xdmf=false", "network.domain_size=8"]
            rc, err = command("run", SCENES / "paper.toml",
                              *sum((["--set", s] for s in sets), []), "--out", Path(d) / "o")
            assert rc in (0, 2, 3), err
            if rc == 2:
                assert len(err) == 1 and str(path) in err[0], err
            tally[f"exit {rc}"] += 1
    one()
    report("network files", dict(tally))


@st.composite
def mutated_import(draw) -> tuple[str, bytes]:
    """The lab's .mat or .inp with bytes changed, cut short or (.inp) a line replaced."""
    suffix = draw(st.sampled_from([".mat", ".inp"]))
    data = bytearray((LAB / ("lab_1001.mat" if suffix == ".mat" else "labinp_1001.inp"))
                     .read_bytes())
    how = draw(st.sampled_from(["bytes", "truncate", "line"] if suffix == ".inp"
                               else ["bytes", "truncate"]))
    if how == "truncate":
        return suffix, bytes(data[:draw(st.integers(0, len(data) - 1))])
    if how == "line":
        lines = data.decode().splitlines()
        i = draw(st.integers(0, len(lines) - 1))
        lines[i] = draw(st.sampled_from(["", "*NODE", "1, nan, 0", "x, y", "*ELEMENT, TYPE=B21",
                                         "3, 3, 3", "*NSET, NSET=CONNECT", "99999999, 1"]))
        return suffix, "\n".join(lines).encode()
    for _ in range(draw(st.integers(1, 8))):
        data[draw(st.integers(0, len(data) - 1))] = draw(st.integers(0, 255))
    return suffix, bytes(data)


def test_mutated_mat_and_inp_files_import_or_are_refused_naming_the_file():
    from fenics_fiber.network.cut import scene_network
    from fenics_fiber.network.files import save_network
    from fenics_fiber.network.importers import import_network
    from fenics_fiber.typed_scene import as_dict
    tally = Counter()
    scene = load_scene(SCENES / "paper.toml")

    @settings(PROFILE, max_examples=N_FILES)
    @given(mutated=mutated_import())
    def one(mutated):
        suffix, content = mutated
        with tempfile.TemporaryDirectory() as d:
            path = Path(d) / f"foreign{suffix}"
            path.write_bytes(content)
            try:
                net = import_network(path, scene)
            except FenicsFiberError as err:
                assert str(path) in str(err) and "\n" not in str(err), str(err)
                tally["refused"] += 1
                return
            save_network(net, Path(d) / "network.geom.json", as_dict(scene.network))
            used = scene.with_network_file(Path(d) / "network.geom.json")
            try:
                scene_network(used)
                tally["imported and cut"] += 1
            except FenicsFiberError as err:
                assert "network.geom.json" in str(err) and "\n" not in str(err), str(err)
                tally["imported, refused when used"] += 1
    one()
    report("imports", dict(tally))
