"""Scene validation and the command line: clear one-line errors, documented results.json."""
import json
import subprocess
import sys

import pytest
from conftest import ROOT, SCENES

from fenics_fiber import scene
from fenics_fiber.scene import SceneError

CLI = [sys.executable, "-m", "fenics_fiber.cli"]


@pytest.mark.parametrize("override,key,words", [
    ("material.EI=-1", "material.EI", "[1e-09, 1e+09]"),
    ("geometry.elements=0", "geometry.elements", "[1, 100000]"),
    ("geometry.elements=2.5", "geometry.elements", "integer"),
    ("load.alpha='ten'", "load.alpha", "number"),
    ("load.direction=[0, 0]", "load.direction", "not both zero"),
    ("model.kinematics='cubic'", "model.kinematics", "nonlinear, linear"),
    ("solver.rtol=1.5", "solver.rtol", "(0, 0.1]"),
    ("material.EAA=1", "material.EAA", "unknown key"),
    ("physics.x=1", "physics", "unknown section"),
    ("solver.stability=1", "solver.stability", "bool"),
    ("load.type='apex_displacement'", "load.type", "toggle"),
])
def test_bad_values_name_key_and_allowed(override, key, words):
    with pytest.raises(SceneError) as err:
        scene.load(SCENES / "cantilever.toml", [override])
    assert err.value.key == key
    assert words in str(err.value)


def test_overrides_parse_toml_values():
    s = scene.load(SCENES / "cantilever.toml", ["load.alpha=10", "load.direction=[1, 0]",
                                                "model.kinematics=linear"])
    assert s["load"]["alpha"] == 10.0 and isinstance(s["load"]["alpha"], float)
    assert s["load"]["direction"] == [1, 0]
    assert s["model"]["kinematics"] == "linear"


def test_every_scene_in_the_repository_is_valid():
    for path in SCENES.glob("*.toml"):
        scene.load(path)


def test_cli_error_is_one_line_without_traceback(tmp_path):
    p = subprocess.run(CLI + ["run", str(SCENES / "cantilever.toml"), "--set", "material.EI=-1",
                              "--out", str(tmp_path)], capture_output=True, text=True, cwd=ROOT)
    assert p.returncode == 2
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and "material.EI" in lines[0] and "Traceback" not in p.stderr
    assert not (tmp_path / "results.json").exists()


def test_cli_missing_scene_file(tmp_path):
    p = subprocess.run(CLI + ["run", "nope.toml", "--out", str(tmp_path)],
                       capture_output=True, text=True, cwd=ROOT)
    assert p.returncode == 2 and "not found" in p.stderr and "Traceback" not in p.stderr


def test_cli_results_document(tmp_path):
    p = subprocess.run(CLI + ["run", str(SCENES / "cantilever.toml"), "--set", "load.alpha=2",
                              "--out", str(tmp_path)], capture_output=True, text=True, cwd=ROOT)
    assert p.returncode == 0, p.stderr
    doc = json.loads((tmp_path / "results.json").read_text())
    for key in ("scene", "versions", "effects", "timing", "solver", "states", "tip"):
        assert key in doc
    assert doc["scene"]["load"]["alpha"] == 2.0                    # as resolved
    assert set(doc["versions"]) >= {"fenics_fiber", "dolfinx", "petsc"}
    assert {"build", "solve", "total"} <= set(doc["timing"])
    assert {"steps", "newton_iterations", "cutbacks"} <= set(doc["solver"])
    for s in doc["states"]:
        assert {"load", "energy", "residual", "negative_eigenvalues"} <= set(s)
    assert (tmp_path / "beam.xdmf").exists() and (tmp_path / "beam.h5").exists()


def test_scene_reference_lists_every_key():
    text = scene.reference_text()
    for sec, fields in scene.SCHEMA.items():
        for key in fields:
            assert f"`{sec}.{key}`" in text


def test_scene_reference_doc_is_current():
    doc = (ROOT / "docs" / "scene-reference.md").read_text()
    assert scene.reference_text() in doc, "run tools/scene-doc.sh"


def test_fingerprint_ignores_defaults_levels_and_the_study_table():
    from fenics_fiber.scene import fingerprint
    base = scene.load(SCENES / "paper.toml")
    same = scene.load(SCENES / "paper.toml", ["load.levels=[0.3]", "study.seeds=[4]",
                                              "network.file=''"])
    assert fingerprint(same) == fingerprint(base)
    older = {sec: dict(vals) for sec, vals in base.items()}
    del older["network"]["file"]                  # a run made before the key existed
    assert fingerprint(older) == fingerprint(base)
    assert fingerprint(scene.load(SCENES / "paper.toml", ["material.EI=2e-4"])) \
        != fingerprint(base)
    assert fingerprint(scene.load(SCENES / "paper.toml", ["network.seed=2"])) \
        != fingerprint(base)


@pytest.mark.parametrize("mechanism", [["mechanisms.formation.enabled=true"],
                                       ["mechanisms.rupture.enabled=true",
                                        "mechanisms.rupture.applies_to='all'"]])
@pytest.mark.parametrize("degree", [1, 3])
def test_links_and_joints_need_the_p2_cells(mechanism, degree):
    # found by the fuzzing: the contact search and the welds take 3 nodes per cell
    with pytest.raises(scene.SceneError, match="model.degree.*need model.degree = 2"):
        scene.load(SCENES / "paper.toml", [*mechanism, f"model.degree={degree}"])


def test_the_command_line_reference_doc_is_current():
    """Every command, option and help text of the parser is in docs/cli-reference.md (words
    compared with whitespace folded: argparse wraps differently from one Python to another)."""
    import argparse

    from fenics_fiber.cli import _parser
    doc = " ".join((ROOT / "docs" / "cli-reference.md").read_text().split())
    parser = _parser()
    subs = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    for name, sub in subs.choices.items():
        assert f"## `fenics-fiber {name}`" in doc, "run tools/scene-doc.sh"
        for action in sub._actions:
            for flag in action.option_strings:
                assert flag in doc, (name, flag)
            if action.help and action.help != argparse.SUPPRESS and "%(" not in action.help:
                assert " ".join(action.help.split()) in doc, (name, action.help)
