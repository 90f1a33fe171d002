"""The package's errors cross process boundaries (a worker pool, an MPI rank) intact."""
import pickle

from fenics_fiber.errors import FenicsFiberError
from fenics_fiber.io.files import DamagedFile
from fenics_fiber.network.graph import NetworkError
from fenics_fiber.scene import SceneError


def test_every_kind_of_error_survives_pickling_with_its_line_and_attributes():
    for err in (NetworkError("inclusion.diameter", "no segment crosses its boundary"),
                SceneError("solver.rtol", "a number in (0, 1)", got="x"),
                DamagedFile("/tmp/out/network.json", "checksum does not match"),
                FenicsFiberError("one line")):
        back = pickle.loads(pickle.dumps(err))
        assert type(back) is type(err) and str(back) == str(err)
        assert back.__dict__ == err.__dict__
    assert pickle.loads(pickle.dumps(NetworkError("k", "why"))).key == "k"
