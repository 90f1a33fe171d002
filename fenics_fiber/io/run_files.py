"""A finished run read back, verified: `open_run(DIR)` gives typed state records, the metrics,
the network and each state's fields (numpy arrays; a pyvista mesh on request).

Every file is checked before it is used: results.json and metrics.json by their checksums,
fibers.npz and every state file by the SHA-256 results.json records (DamagedFile, one line
naming the file). Values are in the scene's units (docs/model.md).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fenics_fiber.io.files import DamagedFile, load_arrays, read_json, verify
from fenics_fiber.typed_scene import Scene


@dataclass(frozen=True)
class State:
    """One accepted state of a run, as results.json records it. load: the load parameter
    (network runs: the driven inclusion strain eps_r; beams: the scene's load measure);
    energy: stored elastic energy; certified: the Newton correction and residual passed
    the certificate; stable: certified and no negative tangent eigenvalue; phase: the
    branch it belongs to ("contraction", "recovery", ...; None for a single beam); level:
    the contraction level of its recovery branch (None otherwise); record: every entry."""
    index: int
    load: float
    energy: float
    certified: bool
    stable: bool
    phase: str | None
    level: float | None
    record: dict


class Run:
    """A finished run directory (written by `fenics-fiber run` or `fenics_fiber.run`)."""

    def __init__(self, directory: str | Path):
        """Read and verify DIR/results.json, DIR/metrics.json (network runs) and every file
        they name; DamagedFile (one line naming the file) when one is missing or damaged."""
        self.directory = Path(directory)
        if not self.directory.is_dir():
            raise DamagedFile(self.directory, "not a run directory (give the --out directory "
                              "of `fenics-fiber run`)")
        doc = read_json(self.directory / "results.json", "results")
        self.document = doc
        self.scene = Scene(doc["scene"], doc.get("scene_file", ""), doc.get("overrides", ()))
        self.is_network = doc["scene"]["geometry"]["type"] == "network"
        self.states = tuple(
            State(i, s["load"], s["energy"], s["certified"], s["stable"], s.get("phase"),
                  s.get("level"), s) for i, s in enumerate(doc["states"]))
        self.error = doc.get("error")
        self.solver = doc["solver"]
        self.metrics = read_json(self.directory / "metrics.json", "metrics") \
            if self.is_network else None
        if self.is_network:
            self._fibers = load_arrays(self.directory / "fibers.npz",
                                       doc["files"]["fibers.npz"], "fiber geometry")
            for s in doc["states"]:
                verify(self.directory / s["state_file"], s["state_sha256"], "state")

    def __repr__(self) -> str:
        return (f"Run({str(self.directory)!r}, {self.scene.scene.name!r}, "
                f"{len(self.states)} states{', stopped' if self.error else ''})")

    @property
    def network(self):
        """The run's network (network runs): a fenics_fiber.network.graph.Network as cut
        and used, read from DIR/network.geom.json (checked)."""
        if not self.is_network:
            raise DamagedFile(self.directory, "a single-beam run has no network")
        from fenics_fiber.network.files import load_network
        return load_network(self.directory / "network.geom.json")

    def fields(self, state: State | int) -> dict:
        """The state's fields as numpy arrays: "x" (n, 2) reference points, "cells" (m, k)
        point indices of each cell, "u" (n, 2) displacement, "theta" (n,) rotation and
        "axial_force" (m,) per cell. Network runs also give per segment "segment_axial_force"
        (length-averaged EA eps), "excess_length" and "segment_energy", and "cell_segment"
        (m,); their cells are P2 (two end points, then the midpoint). Beam runs read the
        XDMF output (output.xdmf), interpolated to the mesh vertices."""
        state = self.states[state] if isinstance(state, int) else state
        if self.is_network:
            return self._network_fields(state)
        return self._beam_fields(state)

    def _network_fields(self, state: State) -> dict:
        s = state.record
        arrays = load_arrays(self.directory / s["state_file"], s["state_sha256"], "state")
        w = arrays["w"].reshape(-1, 3)
        f = self._fibers
        return {"x": f["X"], "cells": f["cell_blocks"], "u": w[:, :2], "theta": w[:, 2],
                "axial_force": arrays["N"][f["cell_segment"]],
                "segment_axial_force": arrays["N"], "excess_length": arrays["xi"],
                "segment_energy": arrays["energy"], "cell_segment": f["cell_segment"]}

    def _beam_fields(self, state: State) -> dict:
        from fenics_fiber.io.xdmf import read_xdmf
        path = self.directory / "beam.xdmf"
        if not path.exists():
            raise DamagedFile(path, "missing: this run wrote no fields (output.xdmf = false)")
        try:
            data = read_xdmf(path)
            series = {k: v[state.index][1] for k, v in data["series"].items()}
        except (OSError, KeyError, IndexError, ValueError) as err:
            raise DamagedFile(path, f"unreadable or incomplete ({type(err).__name__})") \
                from None
        return {"x": data["x"], "cells": data["cells"], "u": series["u"][:, :2],
                "theta": series["theta"].ravel(), "axial_force": series["axial_force"].ravel()}

    def to_pyvista(self, state: State | int):
        """The state as a pyvista.UnstructuredGrid in the deformed configuration's reference
        points (warp with its point data "u"), with point data u, theta and cell data
        axial_force (and network runs' per-cell excess_length)."""
        import pyvista as pv
        fields = self.fields(state)
        cells = fields["cells"]
        kind = pv.CellType.QUADRATIC_EDGE if cells.shape[1] == 3 else pv.CellType.LINE
        points = np.column_stack([fields["x"], np.zeros(len(fields["x"]))])
        grid = pv.UnstructuredGrid(
            np.column_stack([np.full(len(cells), cells.shape[1]), cells]).ravel(),
            np.full(len(cells), kind, dtype=np.uint8), points)
        grid.point_data["u"] = np.column_stack([fields["u"], np.zeros(len(points))])
        grid.point_data["theta"] = fields["theta"]
        grid.cell_data["axial_force"] = fields["axial_force"]
        if self.is_network:
            grid.cell_data["excess_length"] = fields["excess_length"][fields["cell_segment"]]
        return grid


def open_run(directory: str | Path) -> Run:
    """A finished run directory read back and verified (see Run)."""
    return Run(directory)
