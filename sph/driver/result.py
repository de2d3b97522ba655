"""What a run returns: its snapshots (arrays by particle id) and the diagnostics over time."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from sph.core.files import Array
from sph.core.scene import Scene
from sph.core.state import State
from sph.driver.watchdog import Failure


@dataclass
class Snapshot:
    """One output: arrays ordered by particle id (so that engines can be compared one to one)."""
    t: float
    step: int
    id: np.ndarray
    x: np.ndarray
    v: np.ndarray
    m: np.ndarray
    rho: np.ndarray
    p: np.ndarray
    is_wall: np.ndarray

    def arrays(self) -> dict[str, np.ndarray]:
        """What snapshots/NNNNN.npz holds (its layout for the checked reader: SNAPSHOT_LAYOUT)."""
        return {"t": np.array(self.t), "step": np.array(self.step), "id": self.id, "x": self.x,
                "v": self.v, "m": self.m, "rho": self.rho, "p": self.p, "is_wall": self.is_wall}


# Snapshot.arrays as sph.core.files.read_npz checks them, for whoever reads a run folder back
SNAPSHOT_LAYOUT = {"t": Array("real", ()), "step": Array("int", ()), "id": Array("int", ("N",)),
                   "x": Array("real", ("N", "d")), "v": Array("real", ("N", "d")), "m": Array("real", ("N",)),
                   "rho": Array("real", ("N",)), "p": Array("real", ("N",)), "is_wall": Array("bool", ("N",))}


@dataclass
class RunResult:
    scene: Scene
    engine: str
    snapshots: list[Snapshot]
    records: list[dict]
    state: State
    wall_time: float
    steps: int
    folder: Path | None = None
    status: str = "complete"  # or "diverged" (the watchdog stopped it), "interrupted" (a signal)
    failure: Failure | None = None
    summary: dict = field(default_factory=dict)
    probes: dict[str, dict[str, np.ndarray]] = field(default_factory=dict)  # name -> column -> series

    @property
    def diagnostics(self) -> dict[str, np.ndarray]:
        """Every diagnostic as an array over output times (momentum as (outputs, d))."""
        return {k: np.array([r[k] for r in self.records]) for k in self.records[0]}
