"""fenics-fiber movie: one frame per state of the contraction to a level and its recovery."""
import pytest
from conftest import SCENES, cli_in_process
from PIL import Image

import fenics_fiber as ff
from fenics_fiber.analysis.movie import movie_states

pytestmark = pytest.mark.network


@pytest.fixture(scope="module")
def network_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("movie") / "run"
    scene = ff.load_scene(SCENES / "paper.toml", {"network.domain_size": 8,
                                                  "load.levels": [0.2, 0.4],
                                                  "output.xdmf": False})
    return ff.run(scene, out)


@pytest.mark.slow
def test_the_movie_has_a_frame_per_state_of_the_contraction_and_the_recovery(network_run):
    level, states = movie_states(network_run)
    assert level == 0.4
    phases = [s.phase for s in states]
    n = phases.index("recovery")
    assert set(phases[:n]) == {"contraction"} and set(phases[n:]) == {"recovery"}
    assert states[n - 1].record["eps_r"] == 0.4 and states[-1].record["eps_r"] == 0.0
    path = ff.movie(network_run.directory)
    assert path == network_run.directory / "movie_0.40.gif"
    with Image.open(path) as gif:
        assert gif.n_frames == len(states) > 20
    low, states_low = movie_states(network_run, 0.2)
    assert low == 0.2 and max(s.record["eps_r"] for s in states_low) == 0.2
    assert len(states_low) < len(states)


def test_the_command_writes_where_it_is_told_and_refuses_what_it_cannot_show(network_run,
                                                                              tmp_path):
    p = cli_in_process("movie", network_run.directory, "--level", "0.2", "--out",
                       tmp_path / "m.gif")
    assert p.returncode == 0 and (tmp_path / "m.gif").stat().st_size > 0, p.stderr
    assert not p.stderr                           # no VTK, no warning: headless is silent
    p = cli_in_process("movie", network_run.directory, "--level", "0.3")
    assert p.returncode == 2 and "no recovery from level 0.3" in p.stderr
    assert "0.2, 0.4" in p.stderr and len(p.stderr.strip().splitlines()) == 1
    p = cli_in_process("movie", network_run.directory, "--fps", "0")
    assert p.returncode == 2 and "--fps" in p.stderr
    p = cli_in_process("movie", tmp_path / "nothing")
    assert p.returncode == 2 and "not a run directory" in p.stderr
