"""Demo: the large-deflection cantilever (PL^2/EI = 10), solved, written to XDMF and rendered.

Runs scenes/cantilever.toml with load.alpha = 10 through the Python API (fenics_fiber.run),
then reads the XDMF time series back with pyvista and draws every accepted load step's
deformed beam off-screen into OUT/cantilever.png (colour: axial force).
Usage: python demos/render_beam.py --out DIR
"""
import argparse
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def render(xdmf: Path, png: Path):
    if not os.environ.get("DISPLAY"):     # headless: EGL directly, without VTK's failed try of
        os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")   # an X server
    import pyvista as pv
    pv.OFF_SCREEN = True
    reader = pv.get_reader(str(xdmf))
    beams = []
    for t in reader.time_values:
        reader.set_active_time_value(t)
        blocks = reader.read()
        beam = blocks["u"].copy()
        beam.points = beam.points + beam.point_data["u"]          # deformed configuration
        beam.cell_data["axial_force"] = blocks["axial_force"].cell_data["axial_force"]
        beams.append(beam)
    clim = [min(b.cell_data["axial_force"].min() for b in beams),
            max(b.cell_data["axial_force"].max() for b in beams)]
    plotter = pv.Plotter(off_screen=True, window_size=(900, 700))
    for beam in beams:
        plotter.add_mesh(beam, scalars="axial_force", line_width=4, cmap="coolwarm", clim=clim,
                         show_scalar_bar=beam is beams[-1],
                         scalar_bar_args={"title": "axial force (EA eps)"})
    plotter.add_text("cantilever, PL^2/EI = 10: accepted load steps", font_size=10)
    plotter.view_xy()
    plotter.screenshot(str(png))
    plotter.close()


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default="out/demo")
    p.add_argument("--render", metavar="DIR", help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.render:
        render(Path(args.render) / "beam.xdmf", Path(args.render) / "cantilever.png")
        return
    out = Path(args.out)
    import fenics_fiber as ff
    r = ff.run(ff.load_scene(ROOT / "scenes" / "cantilever.toml", {"load.alpha": 10}), out)
    if r.error:
        raise SystemExit(f"render_beam: the run stopped: {r.error['message']}")
    # render in a fresh process: VTK's wheel and the FEniCSx stack crash when loaded together
    subprocess.run([sys.executable, __file__, "--render", str(out)], check=True)
    print(f"wrote {out / 'cantilever.png'}")


if __name__ == "__main__":
    from fenics_fiber.cli import report_errors
    sys.exit(report_errors(main, "render_beam"))
