"""Network generator: statistics targets over seeds, determinism, bad input."""
import numpy as np
import pytest
from conftest import SCENES

from fenics_fiber import load_scene, network, scene
from fenics_fiber.network.graph import NetworkError


def paper(*overrides):
    return load_scene(SCENES / "paper.toml", list(overrides))


@pytest.fixture(scope="module")
def networks():
    out = {}
    for seed in (1, 2, 3, 4):
        p = paper(f"network.seed={seed}")
        out[seed] = network.cut_inclusion(network.generate(p.network), 2.0, 0.05)
    return out


@pytest.mark.parametrize("seed", [1, 2, 3, 4])
def test_statistics_meet_targets(networks, seed):
    st = network.statistics(networks[seed])
    assert abs(st["mean_connectivity"] - 3.4) <= 0.05, st["mean_connectivity"]
    assert abs(st["segment_length"]["mean"] - 1.0) <= 0.02
    assert abs(st["isotropy"]) < 0.05 and abs(st["isotropy_sin"]) < 0.05
    assert st["duplicate_nodes"] == 0
    assert st["segment_length"]["min"] >= 0.05
    assert st["n_attachment_nodes"] >= 1 and st["domain_size"] == 23.0
    assert abs(st["density"]["nodes_per_area"] / 2.0 - 1) < 0.1
    assert st["n_crossings"] > 0                               # quasi-2D: crossings unconnected
    h = 11.5
    assert np.all(np.abs(networks[seed].nodes) <= h + 1e-12)


def test_seed_determines_the_network():
    p = paper("network.seed=7").network
    a, b = network.generate(p), network.generate(p)
    assert np.array_equal(a.nodes, b.nodes) and np.array_equal(a.segments, b.segments)
    c = network.generate(paper("network.seed=8").network)
    assert len(c.nodes) != len(a.nodes) or not np.array_equal(c.nodes, a.nodes)


def test_unreachable_density_names_the_key():
    with pytest.raises(NetworkError) as err:
        network.generate(paper("network.density=0.8").network)
    assert err.value.key == "network.density"


@pytest.mark.parametrize("override,key", [
    ("network.domain_size=3", "network.domain_size"),
    ("inclusion.diameter=12", "inclusion.diameter"),
    ("network.density=-1", "network.density"),
    ("network.valency=[0, 0]", "network.valency"),
    ("network.crop=0.6", "network.crop"),
])
def test_impossible_parameters_are_refused(override, key):
    with pytest.raises(scene.SceneError) as err:
        paper(override)
    assert err.value.key == key
