"""What a network run will need, estimated before it starts, against what this machine has.

The estimates are deliberately high (they were fitted to the measured runs and rounded up):
- dofs = 3 (n + m (2 e - 1)) for n nodes, m segments and e elements per segment (P2: each
  element adds an interior and, between elements, a shared node); a generated network has
  n = density S^2 nodes and m = 1.7 n segments on an S x S domain (mean degree 3.4);
- memory: 300 MiB of libraries plus 20 KiB per dof (the 23 L_f paper network, 18k dofs,
  peaks at ~0.5 GiB);
- disk: 1.5 recorded states per load mark, each a dof vector and three per-segment arrays,
  and as much again for the XDMF when it is written.
"""
from __future__ import annotations

import shutil
from pathlib import Path

from fenics_fiber.errors import FenicsFiberError
from fenics_fiber.network.files import load_network
from fenics_fiber.network.graph import NetworkError
from fenics_fiber.scene import SceneError
from fenics_fiber.typed_scene import Scene

BASE_MEMORY = 300 * 2**20
MEMORY_PER_DOF = 20 * 2**10
STATES_PER_MARK = 1.5


class DiskError(FenicsFiberError, RuntimeError):
    """The output directory has too little free space; str() is one line naming it."""


def _size(n: float) -> str:
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if n < 1024 or unit == "PiB":
            return f"{n:.3g} {unit}"
        n /= 1024
    return ""


def network_size(scene: Scene) -> tuple[float, float]:
    """(nodes, segments) of the scene's network: the file's counts, or the generator's."""
    p = scene.network
    if p.file:
        try:
            net = load_network(scene.network_file())
        except NetworkError:
            return 0.0, 0.0          # the run names what is wrong with the file
        return float(len(net.nodes)), float(len(net.segments))
    n = p.density * p.domain_size ** 2
    return n, 1.7 * n


def load_marks(scene: Scene) -> float:
    """Load marks of the whole program: contraction, then every recovery; a cycles program
    repeats each level's contraction and recovery, a train_sweep program makes load.cycles
    training cycles and one cycle per sweep level."""
    load = scene.load
    levels = load.levels
    every = load.record_every
    cycle = sum(2 * (lv / every + 1) for lv in levels)          # to every level and back
    if load.program == "train_sweep":
        return load.cycles * 2 * (load.train_level / every + 1) + cycle
    contraction = max(levels) / every + len(levels)
    recoveries = sum(levels) / every + len(levels) if load.recovery else 0.0
    later = (load.cycles - 1) * cycle if load.program == "cycles" else 0.0
    return contraction + recoveries + later


def estimate(scene: Scene) -> dict:
    """{"dofs", "memory_bytes", "disk_bytes"} of one network run."""
    n, m = network_size(scene)
    e = scene.network.elements_per_segment
    dofs = 3 * (n + m * (2 * e - 1))
    per_state = 8 * dofs + 24 * m
    if scene.output.xdmf:
        per_state *= 2
    return {"dofs": dofs, "memory_bytes": BASE_MEMORY + MEMORY_PER_DOF * dofs,
            "disk_bytes": STATES_PER_MARK * load_marks(scene) * per_state}


# wall time per dof and load mark of a network run, measured here: the paper scene, seed 1,
# 13 levels, 95 s for 1.94e4 dofs x 256 marks (docs/performance.md); cross-link formation
# made a run ~9x as long, reachable plasticity ~3x (docs/mechanisms.md)
SECONDS_PER_DOF_MARK = 1.9e-5
MECHANISM_FACTORS = {"formation": 9.0, "plasticity": 3.0}


def expected_seconds(scene: Scene) -> float:
    """A network run's expected wall time on one core here: what orders tasks before any
    has been measured (a scheduling estimate, not a promise)."""
    factor = 1.0
    for name, f in MECHANISM_FACTORS.items():
        if getattr(scene.mechanisms, name).enabled:
            factor *= f
    return SECONDS_PER_DOF_MARK * estimate(scene)["dofs"] * load_marks(scene) * factor


def available_memory() -> float:
    """MemAvailable of /proc/meminfo, bytes (inf where it cannot be read)."""
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                return float(line.split()[1]) * 1024
    except OSError:
        pass
    return float("inf")


def check(scene: Scene, out: Path, runs: int = 1, parallel: int = 1):
    """Refuse (SceneError naming the size keys) a network program that would not fit:
    `runs` networks into `out`, `parallel` of them at a time."""
    if scene.geometry.type != "network":
        return
    est = estimate(scene)
    memory = est["memory_bytes"] * parallel
    have = available_memory()
    keys = "network.domain_size / network.density" if not scene.network.file \
        else "network.file"
    if memory > have:
        raise SceneError(keys, f"this run needs an estimated {_size(memory)} of memory "
                         f"({est['dofs']:.3g} dofs x {parallel} at a time); this machine has "
                         f"{_size(have)} available")
    disk = est["disk_bytes"] * runs
    free = shutil.disk_usage(out).free
    if disk > free:
        raise DiskError(f"--out {out}: this run writes an estimated {_size(disk)} "
                        f"({load_marks(scene):.3g} load marks x {runs} network(s)) and "
                        f"{_size(free)} is free (--set output.xdmf=false halves it)")
