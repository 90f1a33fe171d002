"""Command line: `fenics-fiber run SCENE.toml [--set section.key=value ...] --out DIR`.

Bad input ends with one line `fenics-fiber: error: ...` naming the key, exit status 2; a run
that could not pass a load level writes its results (with every converged state) and exits 3.
"""
from __future__ import annotations

import argparse
import sys
import time
import warnings
from pathlib import Path

from fenics_fiber import api
from fenics_fiber.version import __version__
from fenics_fiber.errors import FenicsFiberError
from fenics_fiber.exits import report_errors
from fenics_fiber.io.files import DamagedFile
from fenics_fiber.scene import SceneError


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="fenics-fiber", description=__doc__.splitlines()[0])
    p.add_argument("--version", action="version", version=f"fenics-fiber {__version__}")
    sub = p.add_subparsers(dest="command", required=True)
    r = sub.add_parser("run", help="run one scene and write DIR/results.json and XDMF")
    r.add_argument("scene", help="scene file (TOML)")
    r.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scene key, e.g. --set load.alpha=10 (TOML value)")
    r.add_argument("--out", required=True, help="output directory")
    n = sub.add_parser("network", help="generate a scene's network: DIR/network.geom.json, "
                       "network.json (statistics), network.png, network.msh")
    n.add_argument("scene", help="scene file (TOML) with geometry.type = 'network'")
    n.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    n.add_argument("--out", required=True, help="output directory")
    n.add_argument("--no-mesh", action="store_true", help="skip the gmsh mesh (network.msh)")
    n.add_argument("--from", dest="source", metavar="FILE",
                   help="import a network instead of generating one: the lab generator's "
                   ".mat (nodes, fibers) or an Abaqus .inp (beam elements, node set CONNECT)")
    st = sub.add_parser("study", help="seeds x levels of a network scene (MPI: mpirun -n K): "
                        "DIR/seed_N/ and DIR/study.json (mean and standard error over seeds)")
    st.add_argument("scene", help="scene file (TOML) with geometry.type = 'network'")
    st.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="e.g. --set study.seeds=[1,2] --set load.levels=[0.3,0.6]")
    st.add_argument("--out", required=True, help="output directory")
    st.add_argument("--metrics-only", action="store_true",
                    help="solve nothing: recompute the metrics of finished seeds and study.json")
    sw = sub.add_parser("sweep", help="a study for every combination of varied keys, all seeds "
                        "as one pool of tasks (MPI: mpirun -n K): DIR/<key=value>/ and "
                        "DIR/sweep.json")
    sw.add_argument("scene", help="scene file (TOML) with geometry.type = 'network'")
    sw.add_argument("--vary", action="append", default=[], metavar="KEY=[V1,V2,...]",
                    help="a key and its values (TOML), e.g. --vary "
                    "mechanisms.formation.capture_distance=[0.01,0.02]; repeat for a product")
    sw.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="a fixed override of every variant, e.g. --set study.seeds=[1,2]")
    sw.add_argument("--out", required=True, help="output directory")
    fg = sub.add_parser("figures", help="draw the figures of a study directory (the paper's) "
                        "or of a sweep directory (PNG + PDF in DIR/figures; nothing is "
                        "re-solved)")
    fg.add_argument("study_dir", help="directory written by `fenics-fiber study` or `sweep`")
    mt = sub.add_parser("metrics", help="recompute one network run's metrics.json from its "
                        "saved states (nothing is re-solved)")
    mt.add_argument("run_dir", help="directory written by `fenics-fiber run` (a network scene)")
    mv = sub.add_parser("movie", help="an animated GIF of a network run: the contraction to a "
                        "level and the recovery from it, fibers coloured by axial force")
    mv.add_argument("run_dir", help="directory written by `fenics-fiber run` (a network scene)")
    mv.add_argument("--level", type=float, help="the recovery shown (default: the highest)")
    mv.add_argument("--out", help="the GIF (default RUN_DIR/movie_<level>.gif)")
    mv.add_argument("--fps", type=int, default=8, help="frames per second (default 8)")
    mv.add_argument("--window", type=float, default=5.0,
                    help="half the side of the square shown, L_f (default 5)")
    sub.add_parser("scene-keys", help="print the scene key reference (markdown)")
    return p


def reference_text() -> str:
    """Markdown of every command's --help, at 100 columns (docs/cli-reference.md)."""
    import os
    from unittest import mock
    with mock.patch.dict(os.environ, {"COLUMNS": "100"}):
        parser = _parser()
        subs = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
        parts = [("fenics-fiber", parser)] + [(f"fenics-fiber {name}", p)
                                              for name, p in subs.choices.items()]
        return "\n".join(f"## `{name}`\n\n```text\n{p.format_help().rstrip()}\n```\n"
                         for name, p in parts)


def run_command(scene_path: str, overrides: list[str], out: str) -> int:
    """`fenics-fiber run`: one scene into DIR (results.json, states, XDMF; a network run also
    metrics.json); exit 0, or 3 when a load could not be passed. Under `mpirun -n K` a
    network's recoveries are spread over the ranks."""
    scene = api.load_scene(scene_path, overrides)     # bad input fails before MPI starts
    r = _from_rank0(lambda: api.run(
        scene, out, progress=lambda line: print(line, flush=True),
        step_progress=lambda line: print(line, file=sys.stderr, flush=True)))
    if r is None:
        return 2
    from mpi4py import MPI
    if MPI.COMM_WORLD.rank != 0:
        return 3 if r.error else 0
    if r.error:
        print(f"fenics-fiber: stopped: {r.error['message']}; converged states kept in "
              f"{r.directory / 'results.json'}", file=sys.stderr)
        return 3
    print(f"{r.scene.scene.name}: {len(r.states) - 1} steps, "
          f"{r.solver['newton_iterations']} Newton iterations, final state "
          f"{'stable' if r.states[-1].stable else 'NOT certified stable'}; wrote {r.directory}")
    return 0


def _from_rank0(action):
    """action()'s value; a one-line error is reported by rank 0 only (the other ranks stop
    quietly: None)."""
    try:
        return action()
    except FenicsFiberError:
        from mpi4py import MPI
        if MPI.COMM_WORLD.rank == 0:
            raise
        return None


def network_command(scene_path: str, overrides: list[str], out: str, mesh: bool,
                    source: str | None = None) -> int:
    """`fenics-fiber network`: generate (or load, or import --from a .mat/.inp) and cut a
    scene's network; write its geometry, statistics, picture and mesh."""
    scene = api.load_scene(scene_path, overrides)
    if scene.geometry.type != "network":
        raise SceneError("geometry.type", "the network command needs geometry.type = 'network'",
                         scene.geometry.type)
    from fenics_fiber.network.cut import scene_network
    from fenics_fiber.network.files import save_network
    from fenics_fiber.typed_scene import as_dict
    out_dir = api.output_dir(out)
    with api.holding(out_dir):
        t0 = time.perf_counter()
        if source:    # the conversion is written as it is; the cut is applied when it is used
            from fenics_fiber.network.importers import import_network
            save_network(import_network(source, scene), out_dir / "network.geom.json",
                         as_dict(scene.network))
            scene = scene.with_network_file(out_dir / "network.geom.json")
        net = scene_network(scene, warn=lambda line: print(line, file=sys.stderr))
        timing = {"generate": time.perf_counter() - t0}
        if not source:
            save_network(net, out_dir / "network.geom.json", as_dict(scene.network))
        _network_outputs(net, scene, out_dir, mesh, timing)
    return 0


def _network_outputs(net, scene, out_dir: Path, mesh: bool, timing: dict):
    """network.json (statistics), network.png and (if `mesh`) network.msh of a network."""
    from fenics_fiber.io.files import write_json
    from fenics_fiber.network.cut import network_label
    from fenics_fiber.network.plot import network_png
    from fenics_fiber.network.statistics import statistics as network_statistics
    stats = network_statistics(net)
    if mesh:
        from fenics_fiber.network.mesh import write_msh
        t0 = time.perf_counter()
        write_msh(net, out_dir / "network.msh", scene.network.elements_per_segment)
        timing["mesh"] = time.perf_counter() - t0
    label = network_label(scene)
    network_png(net, out_dir / "network.png", f"{label}: {stats['n_segments']} segments, "
                f"<z> = {stats['mean_connectivity']:.3f}, {stats['n_attachment_nodes']} "
                "attachment nodes")
    write_json(out_dir / "network.json", {"scene": scene.to_dict(), "versions": {
        "fenics_fiber": __version__}, "timing": timing, **stats})
    print(f"{label}: {stats['n_nodes']} nodes, {stats['n_segments']} segments, mean "
          f"connectivity {stats['mean_connectivity']:.3f}, {stats['n_attachment_nodes']} "
          f"attachment nodes; wrote {out_dir}")


def study_command(scene_path: str, overrides: list[str], out: str,
                  metrics_only: bool = False) -> int:
    """`fenics-fiber study`: the seeds of a scene on the MPI ranks, then study.json; exit 3 when a
    seed failed."""
    scene = api.load_scene(scene_path, overrides)
    st = _from_rank0(lambda: api.study(scene, out, progress=lambda line: print(line, flush=True),
                                       metrics_only=metrics_only))
    if st is None:
        return 2
    from mpi4py import MPI
    if MPI.COMM_WORLD.rank != 0:
        return 0
    doc = st.document
    failed = [s for s, r in doc["seeds"].items() if r["status"] != "complete"]
    print(f"study: {len(doc['completed_seeds'])} of {len(doc['seeds'])} seeds complete in "
          f"{doc['timing']['wall_s']:.1f} s on {doc['timing']['ranks']} rank(s); wrote "
          f"{st.directory / 'study.json'}" + (f"; FAILED seeds: {', '.join(failed)}" if failed
                                              else ""), flush=True)
    return 3 if failed else 0


def sweep_command(scene_path: str, vary: list[str], overrides: list[str], out: str) -> int:
    """`fenics-fiber sweep`: every variant's seeds on the MPI ranks, then each study.json and
    sweep.json; exit 3 when a seed failed."""
    scene = api.load_scene(scene_path, overrides)
    sw = _from_rank0(lambda: api.sweep(scene, vary, out,
                                       progress=lambda line: print(line, flush=True)))
    if sw is None:
        return 2
    from mpi4py import MPI
    if MPI.COMM_WORLD.rank != 0:
        return 0
    doc = sw.document
    failed = [f"{v['name']} seed {s}" for v in doc["variants"] for s, r in v["seeds"].items()
              if r["status"] != "complete"]
    print(f"sweep: {len(doc['variants'])} variants x {len(doc['seeds'])} seeds, "
          f"{doc['timing']['tasks'] - len(failed)} of {doc['timing']['tasks']} complete in "
          f"{doc['timing']['wall_s']:.1f} s on {doc['timing']['ranks']} rank(s); wrote "
          f"{sw.directory / 'sweep.json'}" + (f"; FAILED: {', '.join(failed)}" if failed
                                              else ""), flush=True)
    return 3 if failed else 0


def metrics_command(run_dir: str) -> int:
    """`fenics-fiber metrics`: recompute one network run's metrics.json from its saved states."""
    from fenics_fiber.analysis.run_metrics import evaluate_run
    path = Path(run_dir)
    if not (path / "results.json").exists():
        raise DamagedFile(path / "results.json", "missing (give the --out directory of a network "
                      "`fenics-fiber run`, or of one seed of a study)")
    with api.holding(path):
        doc = evaluate_run(path)
    print(f"metrics: {len(doc['levels'])} levels of {doc['run']}; wrote {path / 'metrics.json'}")
    return 0


def figures_command(study_dir: str) -> int:
    """`fenics-fiber figures`: the paper's figures from a study directory."""
    written = api.figures(study_dir)
    print(f"figures: wrote {len(written)} files to {Path(study_dir) / 'figures'}")
    return 0


def main(argv: list[str] | None = None) -> int:
    """The command line; every input or file error is one line on stderr and exit 2."""
    args = _parser().parse_args(argv)
    with warnings.catch_warnings():     # numpy's divide/invalid notes on degenerate input:
        warnings.simplefilter("ignore", RuntimeWarning)   # what comes of it is reported
        return report_errors(lambda: _command(args))


def _command(args) -> int:
    if args.command == "scene-keys":
        from fenics_fiber.scene import reference_text
        print(reference_text())
        return 0
    if args.command == "network":
        return network_command(args.scene, args.set, args.out, not args.no_mesh, args.source)
    if args.command == "study":
        return study_command(args.scene, args.set, args.out, args.metrics_only)
    if args.command == "sweep":
        return sweep_command(args.scene, args.vary, args.set, args.out)
    if args.command == "figures":
        return figures_command(args.study_dir)
    if args.command == "movie":
        path = api.movie(args.run_dir, args.out, level=args.level, fps=args.fps,
                         window=args.window)
        print(f"movie: wrote {path}")
        return 0
    if args.command == "metrics":
        return metrics_command(args.run_dir)
    return run_command(args.scene, args.set, args.out)


if __name__ == "__main__":
    sys.exit(main())
