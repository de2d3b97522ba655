"""What every engine offers and returns: the Engine protocol, one Evaluation, and the run errors.

Both engines implement ``Engine`` on a ``State``; the run driver, the cross-check and explain use
only this interface, so an engine can be swapped without touching them.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from sph.core.budget import WorkBook
from sph.core.scene import Scene
from sph.core.state import State


@dataclass
class Evaluation:
    """Lecture steps 1-3 at one state, in the state's particle order: density, pressure, acceleration.

    ``terms`` holds each force term's acceleration where an engine keeps them (the reference does);
    ``pairs`` counts the interacting ordered pairs (i, j), i != j; ``drho`` is d rho/dt with
    continuity density (None with summation); ``fill`` the kernel completeness S_i = sum_j m_j W_ij / rho0
    over all particles, self included: the rest volumes m_j / rho0 filling the kernel, from positions
    and masses only (1 where the kernel is full; the diagnostics' free-surface test).
    """
    rho: np.ndarray
    p: np.ndarray
    a: np.ndarray
    terms: dict[str, np.ndarray] = field(default_factory=dict)
    pairs: int = 0
    drho: np.ndarray | None = None
    fill: np.ndarray | None = None


class Engine(Protocol):
    """The interface of ``sph.reference.engine.ReferenceEngine`` and ``sph.fast.engine.FastEngine``."""

    name: str
    scene: Scene
    last_rho: np.ndarray | None  # density of the latest acceleration, in state order (watchdog)
    book: WorkBook  # the energy budget: each non-conservative term's work so far (sph/core/budget.py)

    def check_size(self, n: int) -> None:
        """Raise ValueError if the engine cannot take n particles."""

    def memory_bytes(self, n: int) -> int:
        """An estimate of the memory a step at n particles holds at its peak (for the preflight)."""

    def evaluate(self, state: State) -> Evaluation:
        """Steps 1-3 at the state, in its own particle order; the state is not changed."""

    def densities(self, state: State) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Evaluation.rho, .p and .fill at the state without the forces (an output's diagnostics)."""

    def step(self, state: State, dt: float) -> None:
        """Steps 1-5: advance the state by dt (an engine may reorder the particles; ids follow)."""

    def interpolate(self, state: State, points: np.ndarray, shepard: bool = True) -> dict[str, np.ndarray]:
        """Step 6: velocity, density, pressure (and the Shepard sum) at the points."""

    def checkpoint_data(self) -> dict[str, np.ndarray]:
        """What the engine needs beyond the State to resume bit for bit."""

    def restore(self, state: State, data: dict[str, np.ndarray]) -> None:
        """Take back what ``checkpoint_data`` gave."""


class RunDiverged(RuntimeError):
    """The state stopped being physical (non-finite, or far beyond c0): the run cannot go on.

    ``failure`` (a sph.driver.watchdog.Failure) names the step, the particle and the likely cause
    where the run driver found them; ``folder`` is the run folder holding the last good state and
    the report."""

    def __init__(self, message: str, failure: Any = None, folder: Any = None):
        super().__init__(message)
        self.failure, self.folder = failure, folder


class RunInterrupted(RuntimeError):
    """Ctrl-C or SIGTERM: the run finished its step, wrote a checkpoint and stopped."""
