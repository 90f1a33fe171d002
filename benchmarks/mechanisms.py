"""What each mechanism costs beside the elastic run of the same networks, and where the time
goes. The paper scene (static, XDMF off) on a few networks at two levels, one process per
case and network: elastic; cross-link formation (capture 0.01 L_f) with and without rupture
(5 segment Euler loads); joint rupture (applies_to = all, 1 Euler load); plasticity (yield
0.5%, H/EA 0.1) with and without hinges; plasticity out of reach (yield 10%); perfect
plasticity (yield 0.5%, H = 0).

Per case, summed over the networks: wall (the run's own total), steps, Newton iterations,
events, event-location solves, and the split of the time, each an inclusive share of the wall:
- newton: the Newton solves (stats.timing), of them residual and Jacobian assembly (with the
  Python terms of links and joints and the plastic commit: `hooks`, from cProfile; the
  plastic return mapping itself is in the compiled forms);
- factor / solve: PETSc's log of the Cholesky and LU factorisations and the triangular solves
  (everywhere: Newton, certificate, eigen solver);
- certificate, eigen: the certificate (stats.timing) and SLEPc's EPSSolve within it;
- events: the event hook (stats.timing), with its location solves; contact: cProfile's
  contact search anywhere (model/link_events.py: the candidate pairs and their closest
  points).
Ratios are against the elastic case of the same networks, measured in this one run.

Usage: python benchmarks/mechanisms.py [--out out/bench] [--seeds 1,2,3] [--size 10]
       [--levels 0.3,0.6] [--cases elastic,formation] [--repeat 2] [--full]
--repeat R: R rounds over every case, each case and network keeping its fastest run (the
  machines here are shared: one slow spell can double one case's time).
--full: the study's networks (23 L_f, seeds 1-8) at its 13 levels (hours).
"""
import argparse
import cProfile
import json
import pstats
import subprocess
import sys
from pathlib import Path

from fresh_output import fresh

ROOT = Path(__file__).resolve().parent.parent
PLASTIC = "mechanisms.plasticity."
FORMATION = "mechanisms.formation."
RUPTURE = "mechanisms.rupture."
PLASTICITY = [PLASTIC + "enabled=true", PLASTIC + "yield_strain=0.005", PLASTIC + "hardening=0.1"]
CASES = {
    "elastic": [],
    "formation": [FORMATION + "enabled=true", FORMATION + "capture_distance=0.01"],
    "formation+rupture": [FORMATION + "enabled=true", FORMATION + "capture_distance=0.01",
                          RUPTURE + "enabled=true", RUPTURE + "critical_force=5"],
    "joint rupture": [RUPTURE + "enabled=true", RUPTURE + "applies_to=all",
                      RUPTURE + "critical_force=1"],
    "plasticity": PLASTICITY,
    "plasticity+hinges": PLASTICITY + [PLASTIC + "bending=true"],
    "plasticity out of reach": [PLASTIC + "enabled=true", PLASTIC + "yield_strain=10"],
    "perfect plasticity": [PLASTIC + "enabled=true", PLASTIC + "yield_strain=0.005",
                           PLASTIC + "hardening=0"],
}
FACTOR_EVENTS = ("MatCholFctrSym", "MatCholFctrNum", "MatLUFactorSym", "MatLUFactorNum")
SHARES = ("newton", "residual", "jacobian", "hooks", "factor", "solve", "certificate", "eigen",
          "events", "contact")


def profiled_run(scene_sets: list[str], out: Path) -> dict:
    """One run of the paper scene in this process under cProfile and PETSc's log: its
    counts and the split of its time (see the module docstring)."""
    from petsc4py import PETSc

    from fenics_fiber import cli
    PETSc.Log.begin()
    profile = cProfile.Profile()
    profile.enable()
    rc = cli.main(["run", str(ROOT / "scenes/paper.toml"),
                   *sum((["--set", s] for s in ["output.xdmf=false", *scene_sets]), []),
                   "--out", str(out)])
    profile.disable()
    if rc not in (0, 3):
        raise SystemExit(f"mechanisms: the run in {out} exited {rc}")
    doc = json.loads((out / "results.json").read_text())
    solver, timing = doc["solver"], doc["solver"]["timing"]
    stats = pstats.Stats(profile).stats

    def inclusive(pattern: str, name: str) -> float:
        return sum(v[3] for (f, _, n), v in stats.items() if pattern in f and n == name)

    def calls_from(callee: str, callers: tuple[str, ...]) -> int:
        total = 0
        for (f, _, n), v in stats.items():
            if n == callee and f.endswith("continuation.py"):
                total += sum(c[1] for (cf, _, cn), c in v[4].items() if cn in callers)
        return total

    def perf(event: str) -> float:
        return PETSc.Log.Event(event).getPerfInfo()["time"]

    hooks = sum(inclusive(module, name) for module in ("model/crosslinks.py", "model/joints.py")
                for name in ("add_residual", "add_jacobian")) + \
        inclusive("model/plasticity.py", "commit")
    return {
        "wall_s": doc["timing"]["total"], "steps": solver["steps"],
        "newton_iterations": solver["newton_iterations"], "events": len(solver["events"]),
        "location_solves": calls_from("solve_at", ("locate", "_passing_event")),
        "flagged": sum(bool(s.get("flagged")) for s in doc["states"]),
        "states": len(doc["states"]),
        "newton": timing["newton"], "residual": timing["newton.residual"],
        "jacobian": timing["newton.jacobian"], "hooks": hooks,
        "factor": sum(perf(e) for e in FACTOR_EVENTS), "solve": perf("MatSolve"),
        "certificate": timing["certificate"], "eigen": perf("EPSSolve"),
        "events_s": timing["events"], "contact": sum(inclusive("model/link_events.py", name)
                                                for name in ("_candidate_pairs", "_closest")),
    }


def case(out: Path, sets: list[str]) -> dict:
    """Run one case and network in a fresh process (`--one`) and read what it measured."""
    out = fresh(out)
    cmd = [sys.executable, __file__, "--one", json.dumps(sets), "--out", str(out)]
    done = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
    if done.returncode:
        raise SystemExit(f"mechanisms: the case {sets} failed:\n{done.stderr[-2000:]}")
    return json.loads((out / "profile.json").read_text())


def table(rows: dict[str, dict]) -> str:
    """The cases side by side: counts, time ratio to elastic, and the shares of the wall."""
    base = rows.get("elastic")
    head = (f"{'case':<24}{'wall s':>8}{'x el.':>7}{'steps':>7}{'Newton':>8}{'x el.':>7}"
            f"{'events':>7}{'loc.':>6}{'flag':>5}" + "".join(f"{s[:7]:>8}" for s in SHARES))
    lines = [head, "-" * len(head)]
    for name, r in rows.items():
        t_ratio = r["wall_s"] / base["wall_s"] if base else float("nan")
        n_ratio = r["newton_iterations"] / base["newton_iterations"] if base else float("nan")
        shares = "".join(f"{100 * r['events_s' if s == 'events' else s] / r['wall_s']:>7.0f}%"
                         for s in SHARES)
        lines.append(f"{name:<24}{r['wall_s']:>8.1f}{t_ratio:>7.2f}{r['steps']:>7}"
                     f"{r['newton_iterations']:>8}{n_ratio:>7.2f}{r['events']:>7}"
                     f"{r['location_solves']:>6}{r['flagged']:>5}{shares}")
    return "\n".join(lines)


def fastest(repeats: list[dict]) -> dict:
    """The fastest of repeated runs of one case and network, which must agree in every count
    (the runs are deterministic)."""
    counts = ("steps", "newton_iterations", "events", "location_solves", "flagged", "states")
    if any(r[k] != repeats[0][k] for r in repeats for k in counts):
        raise SystemExit("mechanisms: repeated runs of one case and network differ in their "
                         "counts: " + "; ".join(str({k: r[k] for k in counts}) for r in repeats))
    return min(repeats, key=lambda r: r["wall_s"])


def summed(parts: list[dict]) -> dict:
    """The networks' measurements of one case added up."""
    return {k: sum(p[k] for p in parts) for k in parts[0]}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="out/bench")
    ap.add_argument("--seeds", default="1,2,3")
    ap.add_argument("--size", type=float, default=10.0, help="network domain size, L_f")
    ap.add_argument("--levels", default="0.3,0.6")
    ap.add_argument("--cases", default=",".join(CASES), help="comma-separated case names")
    ap.add_argument("--full", action="store_true", help="the study's networks and levels")
    ap.add_argument("--repeat", type=int, default=1,
                    help="rounds over every case; each case and network keeps its fastest")
    ap.add_argument("--one", help=argparse.SUPPRESS)    # a child: these scene sets, in --out
    args = ap.parse_args()
    if args.one is not None:
        out = Path(args.out)
        (out / "profile.json").write_text(json.dumps(profiled_run(json.loads(args.one), out)))
        return
    names = [c for c in args.cases.split(",") if c]
    unknown = [c for c in names if c not in CASES]
    if unknown:
        raise SystemExit(f"mechanisms: unknown case {unknown[0]!r}; known: {', '.join(CASES)}")
    if args.full:
        seeds, common = range(1, 9), []
    else:
        seeds = [int(s) for s in args.seeds.split(",")]
        common = [f"network.domain_size={args.size}", f"load.levels=[{args.levels}]"]
    base = Path(args.out) / "mechanisms"
    runs = {}               # (case, seed) -> the measurements of every round
    for r in range(args.repeat):          # rounds over every case: a slow spell hits them all
        for i, name in enumerate(names):
            for seed in seeds:
                got = case(base / f"case{i}-seed{seed}",
                           [*common, f"network.seed={seed}", *CASES[name]])
                runs.setdefault((name, seed), []).append(got)
                print(f"  round {r + 1}, {name}, seed {seed}: {got['wall_s']:.1f} s",
                      file=sys.stderr)
    per_network = {name: [fastest(runs[name, seed]) for seed in seeds] for name in names}
    rows = {name: summed(parts) for name, parts in per_network.items()}
    setting = ("the study's networks (23 L_f, seeds 1-8), 13 levels" if args.full else
               f"{args.size:g} L_f, seeds {args.seeds}, levels {args.levels}")
    setting += f"; the fastest of {args.repeat} round(s)"
    print(f"paper scene, static, XDMF off: {setting}; shares are inclusive (% of wall)")
    print(table(rows))
    Path(args.out).mkdir(parents=True, exist_ok=True)
    (Path(args.out) / "mechanisms.json").write_text(json.dumps(
        {"setting": setting, "cases": {k: CASES[k] for k in names}, "summed": rows,
         "per_network": per_network}, indent=1))


if __name__ == "__main__":
    main()
