"""The probe stiffness of each seed's recovered matrix against its virgin one, read from a
study's checked seed files (nothing re-solved). Probes of the contraction-recovery program
only: those of a cycle or a training stage are left out."""
from __future__ import annotations

from pathlib import Path

from fenics_fiber.io.files import read_json
from fenics_fiber.io.study_files import StudyError


def recovered_probes(study_dir: Path, seeds) -> list[dict]:
    """Per seed: {"seed", "virgin": its virgin probe, "recovered": {level: probe with
    "ratio" = k_rec / k_virgin}} (stiffness and force in EA L_f units)."""
    out = []
    for seed in seeds:
        path = Path(study_dir) / f"seed_{seed}" / "results.json"
        probes = read_json(path, "seed results").get("probes") or []
        virgin = [p for p in probes if p["at"] == "virgin"]
        if not virgin:
            raise StudyError(f"{path}: no probe of the virgin matrix (run the study with "
                             "--set probe.enabled=true)")
        k0 = virgin[0]["stiffness"]
        recovered = {p["level"]: p | {"ratio": p["stiffness"] / k0} for p in probes
                     if p["at"] == "recovered" and p.get("cycle") is None
                     and p.get("stage") is None}
        out.append({"seed": seed, "virgin": virgin[0], "recovered": recovered})
    return out
