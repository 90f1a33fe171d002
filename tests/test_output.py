"""XDMF output that meshio and pyvista read back, and the rendering demo."""
import os
import subprocess
import sys

import numpy as np
import pytest
from conftest import ROOT, SCENES, cli_in_process

NO_PYVISTA = os.environ.get("FENICS_FIBER_NO_PYVISTA") == "1"   # set in the Debian-13 root only


def test_xdmf_time_series_round_trip(run_scene):
    """The XDMF index lists one time per accepted state; its HDF5 arrays hold the solution."""
    import xml.etree.ElementTree as ET

    import h5py
    r = run_scene("cantilever", "load.alpha=10", xdmf=True)
    root = ET.parse(r["out"] / "beam.xdmf").getroot()
    series = {g.get("Name"): g for g in root.iter("Grid") if g.get("GridType") == "Collection"}
    assert set(series) == {"u", "theta", "axial_force"}
    times = [float(t.get("Value")) for t in series["u"].iter("Time")]
    assert np.allclose(times, [s["load"] for s in r["states"]])
    last = list(series["u"].iter("DataItem"))[-1].text.split(":")[1]
    N_last = list(series["axial_force"].iter("DataItem"))[-1].text.split(":")[1]
    with h5py.File(r["out"] / "beam.h5") as h5:
        x = h5["/Mesh/mesh/geometry"][:]
        u = h5[last][:]
        N = h5[N_last][:]
    tip = np.argmax(x[:, 0])
    assert u[tip, 1] == pytest.approx(r["tip"]["u_y"], abs=1e-12)
    assert np.all(np.abs(N) <= 1.05 * 10 * 1e-6)      # |EA eps| <= P: Gauss-point sampling


@pytest.mark.parametrize("name,sets", [
    ("cantilever", ()), ("column", ()),
    ("cantilever", ("mechanisms.plasticity.enabled=true", "mechanisms.plasticity.yield_strain=1e-6",
                    "load.alpha=2"))])
def test_unloading_writes_its_xdmf_at_the_default_output_settings(run_scene, name, sets):
    """Loading and unloading pass every load twice: the XDMF time is the load path length,
    strictly increasing, and the last step holds the last state."""
    from fenics_fiber import scene
    from fenics_fiber.io.xdmf import read_xdmf
    assert scene.load(SCENES / f"{name}.toml", [])["output"]["xdmf"] is True
    r = run_scene(name, "load.unload=true", *sets, xdmf=None)
    assert r["error"] is None and r["states"][-1]["load"] == 0.0
    series = read_xdmf(r["out"] / "beam.xdmf")["series"]
    times = np.array([t for t, _ in series["u"]])
    loads = np.array([s["load"] for s in r["states"]])
    assert len(times) == len(loads) and np.all(np.diff(times) > 0)
    assert times == pytest.approx(np.concatenate([[loads[0]], loads[0] + np.cumsum(
        np.abs(np.diff(loads)))]), abs=1e-12)
    assert times[-1] == pytest.approx(2 * loads.max(), abs=1e-12)
    x = read_xdmf(r["out"] / "beam.xdmf")["x"]
    tip = np.argmax(x[:, 0])                      # both beams lie along +x, length 1
    u_tip = series["u"][-1][1][tip]
    assert u_tip[:2] == pytest.approx([r["tip"]["u_x"], r["tip"]["u_y"]], abs=1e-12)
    if sets:      # the beam yielded: its permanent elongation is the tip's after unloading
        assert r["plasticity"]["yielded_length"] > 0.1
        assert r["tip"]["u_x"] == pytest.approx(r["plasticity"]["plastic_elongation"], rel=1e-9)


@pytest.mark.skipif(NO_PYVISTA, reason="pyvista is installed in the host venv only")
def test_pyvista_opens_the_xdmf(run_scene):
    r = run_scene("cantilever", xdmf=True)
    code = ("import pyvista, sys; rd = pyvista.get_reader(sys.argv[1]); "
            "rd.set_active_time_value(rd.time_values[-1]); b = rd.read(); "
            "print(len(rd.time_values), b['u'].point_data['u'].shape[0])")
    p = subprocess.run([sys.executable, "-c", code, str(r["out"] / "beam.xdmf")],
                       capture_output=True, text=True)
    assert p.returncode == 0, p.stderr[-2000:]
    steps, npts = map(int, p.stdout.split())
    assert steps == len(r["states"]) and npts == 9


@pytest.mark.skipif(NO_PYVISTA, reason="pyvista is installed in the host venv only")
def test_demo_renders_png_with_pyvista(tmp_path):
    p = subprocess.run([sys.executable, str(ROOT / "demos" / "render_beam.py"), "--out",
                        str(tmp_path)], capture_output=True, text=True, cwd=ROOT)
    assert p.returncode == 0, p.stderr[-2000:]
    assert "X server" not in p.stderr               # headless: no failed X attempt printed
    png = tmp_path / "cantilever.png"
    assert png.stat().st_size > 5000
    from PIL import Image
    img = np.asarray(Image.open(png).convert("L"))
    assert img.std() > 5                                # not a blank frame


@pytest.mark.network
def test_network_xdmf_and_fig3_demo(tmp_path):
    """Network XDMF carries excess length per fiber; the Fig. 3a-b demo renders from it."""
    from fenics_fiber.io.xdmf import read_xdmf
    run = tmp_path / "run"
    p = cli_in_process("run", SCENES / "paper.toml", "--set", "network.domain_size=8",
                       "--set", "load.levels=[0.3]", "--out", run)
    assert p.returncode == 0, p.stderr[-2000:]
    data = read_xdmf(run / "xdmf" / "contraction.xdmf")
    assert {"u", "theta", "axial_force", "excess_length"} <= set(data["series"])
    t, xi = data["series"]["excess_length"][-1]
    assert t == pytest.approx(0.3) and xi.max() > 1e-3 and len(xi) == len(data["cells"])
    p = subprocess.run([sys.executable, str(ROOT / "demos" / "render_network.py"), str(run),
                        "--level", "0.3"], capture_output=True, text=True, cwd=ROOT)
    assert p.returncode == 0, p.stderr[-2000:]
    assert (run / "network_0.30.png").stat().st_size > 10000
