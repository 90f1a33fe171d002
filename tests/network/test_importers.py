"""Importers of the lab's networks: the generator's .mat and the Abaqus .inp, converted exactly
as their conversion rules state (reference files converted independently)."""
import json
import subprocess
import sys

import numpy as np
import pytest
from conftest import ROOT, SCENES

from fenics_fiber.network.importers import ImportFailed, from_inp, from_mat, read_mat

DATA = ROOT / "tests" / "data" / "lab-networks"


def reference(name):
    folder = DATA if name.startswith("labinp") else ROOT / "data" / "lab-networks"
    return json.loads((folder / f"{name}.geom.json").read_text())


def test_mat_converts_to_the_reference_network():
    net, ref = from_mat(DATA / "lab_1001.mat", 23.0), reference("lab_1001")
    assert np.array_equal(net.nodes, np.array(ref["nodes"]))          # bitwise
    assert np.array_equal(net.segments, np.array(ref["segments"]))
    assert len(net.attachment) == 0                                    # uncut
    assert net.report["scale_network_units_per_Lf"] == \
        ref["report"]["scale_network_units_per_Lf"]
    assert np.hypot(*(net.nodes[net.segments[:, 0]] - net.nodes[net.segments[:, 1]]).T) \
        .mean() == pytest.approx(1.0, abs=1e-12)


def test_inp_converts_to_the_reference_network():
    net, ref = from_inp(DATA / "labinp_1001.inp", 23.0, 2.0), reference("labinp_1001")
    assert np.array_equal(net.nodes, np.array(ref["nodes"]))
    assert np.array_equal(net.segments, np.array(ref["segments"]))
    assert net.attachment.tolist() == ref["attachment"] and net.radius == 1.0


def test_mat_v73_is_read_through_hdf5(tmp_path):
    h5py = pytest.importorskip("h5py")
    nodes, fibers = read_mat(DATA / "lab_1001.mat")
    path = tmp_path / "v73.mat"
    with h5py.File(path, "w", userblock_size=512) as f:
        f["nodes"] = nodes.T                          # MATLAB stores column-major
        f["fibers"] = (fibers + 1).astype(float).T
    with open(path, "r+b") as f:                      # the MATLAB 7.3 header (128 bytes)
        text = b"MATLAB 7.3 MAT-file, Platform: GLNXA64, Created on: test HDF5 schema 1.00 ."
        f.write(text.ljust(116, b" ") + bytes(8) + b"\x00\x02" + b"IM")
    again, again_fibers = read_mat(path)
    assert np.array_equal(again, nodes) and np.array_equal(again_fibers, fibers)


def test_bad_foreign_files(tmp_path):
    inp = tmp_path / "no_connect.inp"
    inp.write_text("*NODE\n1, 0.0, 0.0\n2, 1.0, 0.0\n*ELEMENT, TYPE=B21, ELSET=F\n1, 1, 2\n")
    with pytest.raises(ImportFailed, match="no node set CONNECT"):
        from_inp(inp, 23.0, 2.0)
    mat = tmp_path / "junk.mat"
    mat.write_bytes(b"not a mat file at all" * 20)
    with pytest.raises(ImportFailed, match="not a readable MATLAB file"):
        read_mat(mat)
    mat.write_text("hello world\n")            # scipy's own IndexError, inside the reader
    with pytest.raises(ImportFailed, match="junk.mat: not a readable MATLAB file"):
        read_mat(mat)
    mat.write_bytes(b"")
    with pytest.raises(ImportFailed, match="junk.mat: not a readable MATLAB file"):
        read_mat(mat)
    with pytest.raises(ImportFailed, match="is a directory"):
        read_mat(tmp_path)
    nan = tmp_path / "nan.inp"
    nan.write_text("*NODE\n1, nan, 0.0\n2, 1.0, 0.0\n*ELEMENT, TYPE=B21, ELSET=F\n1, 1, 2\n")
    with pytest.raises(ImportFailed, match="line 2 cannot be read"):
        from_inp(nan, 23.0, 2.0)
    loops = tmp_path / "loops.inp"
    loops.write_text("*NODE\n1, 0.0, 0.0\n*ELEMENT, TYPE=B21, ELSET=F\n1, 1, 1\n")
    with pytest.raises(ImportFailed, match="joins a node to itself"):
        from_inp(loops, 23.0, 2.0)
    binary = tmp_path / "binary.inp"
    binary.write_bytes(b"\xff\xfe*NODE\n")
    with pytest.raises(ImportFailed, match="binary.inp: not a readable Abaqus input"):
        from_inp(binary, 23.0, 2.0)


def test_cli_from_writes_the_converted_network(tmp_path):
    p = subprocess.run([sys.executable, "-m", "fenics_fiber.cli", "network",
                        str(SCENES / "paper.toml"), "--no-mesh", "--from",
                        str(DATA / "labinp_1001.inp"), "--out", str(tmp_path)],
                       capture_output=True, text=True, cwd=ROOT)
    assert p.returncode == 0, p.stderr[-2000:]
    assert "13 attachment nodes" in p.stdout
    doc = json.loads((tmp_path / "network.geom.json").read_text())
    assert doc["nodes"] == reference("labinp_1001")["nodes"]
    p = subprocess.run([sys.executable, "-m", "fenics_fiber.cli", "network",
                        str(SCENES / "paper.toml"), "--from", str(tmp_path / "x.csv"),
                        "--out", str(tmp_path / "o")], capture_output=True, text=True, cwd=ROOT)
    assert p.returncode == 2 and "x.csv" in p.stderr and "Traceback" not in p.stderr
