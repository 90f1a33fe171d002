"""The recovered-against-virgin probe stiffness of each seed, from the seed files: the ratio
of the files' own numbers, programs' cycle and stage probes left out, a seed without a virgin
probe refused in one line naming its file."""
import pytest

from fenics_fiber.analysis.probes import recovered_probes
from fenics_fiber.io.files import write_json
from fenics_fiber.io.study_files import StudyError


def probe(at, level, stiffness, **tags):
    return {"at": at, "level": level, "stiffness": stiffness, "force": 0.0,
            "certified": True, "stable": True} | tags


def seed(study, n, probes):
    (study / f"seed_{n}").mkdir(parents=True)
    write_json(study / f"seed_{n}" / "results.json", {"probes": probes})


def test_ratios_are_the_files_own_and_programs_are_left_out(tmp_path):
    seed(tmp_path, 1, [probe("virgin", None, 0.08), probe("recovered", 0.2, 0.02),
                       probe("recovered", 0.4, 0.01), probe("recovered", 0.4, 0.5, cycle=2)])
    seed(tmp_path, 2, [probe("virgin", None, 0.05), probe("contracted", 0.2, 0.3),
                       probe("recovered", 0.2, 0.05)])
    one, two = recovered_probes(tmp_path, [1, 2])
    assert one["virgin"]["stiffness"] == 0.08
    assert {lv: p["ratio"] for lv, p in one["recovered"].items()} == {0.2: 0.25, 0.4: 0.125}
    assert {lv: p["ratio"] for lv, p in two["recovered"].items()} == {0.2: 1.0}


def test_a_seed_without_a_virgin_probe_is_refused(tmp_path):
    seed(tmp_path, 3, [probe("recovered", 0.2, 0.02)])
    with pytest.raises(StudyError, match="seed_3/results.json: no probe of the virgin"):
        recovered_probes(tmp_path, [3])
