"""Preflight: what a scene will cost, checked before anything is allocated or written.

The particle count comes from the geometry (fluid blocks and wall shells counted, not built), the
memory from the engine's own estimate at that count (plus the output grid), the number of steps
from t_end and the time step the scene implies at its start (a lower bound: the step only shrinks
as the flow speeds up). A scene past a limit is refused with the figures, the limit and the key to
change; ``--allow-large`` lets an expert go past the memory and step limits knowingly.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sph.core.protocol import Engine
from sph.core.scene import Scene, SceneError
from sph.core.state import count_particles
from sph.core.timestep import stable_dt

MAX_STEPS = 10**8      # a run that needs more steps than this is almost surely a typo in dt or cfl
MEMORY_SHARE = 0.9     # of the memory available now, the most a run may plan to take


@dataclass(frozen=True)
class Plan:
    """What the preflight found: particles, memory [bytes] and steps (a lower bound)."""
    fluid: int
    walls: int
    memory: int
    steps: float

    @property
    def n(self) -> int:
        return self.fluid + self.walls


def available_memory() -> int:
    """The smaller of MemAvailable and what the cgroup (v2 or v1) still allows this process."""
    limits = []
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    limits.append(int(line.split()[1]) * 1024)
    except (OSError, ValueError, IndexError):
        pass
    for limit_file, usage_file in (("/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory.current"),
                                   ("/sys/fs/cgroup/memory/memory.limit_in_bytes",
                                    "/sys/fs/cgroup/memory/memory.usage_in_bytes")):
        try:
            limit = Path(limit_file).read_text().strip()
            if limit != "max" and int(limit) < 2**60:
                limits.append(int(limit) - int(Path(usage_file).read_text().strip()))
            break
        except (OSError, ValueError):
            continue
    if not limits:  # not Linux: what the machine has
        try:
            limits.append(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
        except (ValueError, OSError, AttributeError):
            return 2**62
    return max(0, min(limits))


def grid_geometry(scene: Scene) -> tuple[np.ndarray, float, tuple[int, ...]]:
    """The step-6 output grid's lower corner, spacing and points per axis (nothing laid)."""
    grid = scene.output.grid
    spacing = grid.spacing or scene.discretisation.dx
    lower = np.array(grid.lower or scene.domain.lower, dtype=float)
    upper = np.array(grid.upper or scene.domain.upper, dtype=float)
    return lower, spacing, tuple(int(n) + 1 for n in np.floor((upper - lower) / spacing + 1e-9))


def grid_count(scene: Scene) -> int:
    """Points of the step-6 output grid (0 without "vti" output), counted from its corners."""
    return math.prod(grid_geometry(scene)[2]) if "vti" in scene.output.formats else 0


def steps_needed(scene: Scene) -> float:
    """t_end over the first step: exact for a fixed dt, a lower bound for "auto"."""
    dt = scene.time.dt
    if isinstance(dt, str):
        g = scene.effects.gravity
        dt = scene.time.cfl * stable_dt(scene, 0.0, float(np.linalg.norm(g.g)) if g is not None else 0.0)
    return scene.scene.t_end / dt if dt > 0 and math.isfinite(dt) else 0.0


RUN_WAY_OUT = "use a larger dx (or output.grid.spacing), or --allow-large to try anyway"


def preflight(scene: Scene, engine: Engine, allow_large: bool = False, advice: str = "",
              way_out: str = RUN_WAY_OUT, steps: bool = True) -> Plan:
    """Count, estimate and refuse (SceneError, exit status 2) before anything is built.

    Each refusal ends with the calling command's way out, so that no command suggests an option it
    does not have: ``advice`` for the engine's own size limit (e.g. "use --engine fast"),
    ``way_out`` for the memory limit. ``steps`` checks the step budget (for commands that run to t_end)."""
    fluid, walls = count_particles(scene)
    n = fluid + walls
    try:
        engine.check_size(n)
    except ValueError as e:
        raise SceneError("discretisation.dx", f"{e}{': ' + advice if advice else ''}") from None
    d = scene.dim
    grid = grid_count(scene)
    memory = engine.memory_bytes(n) + grid * 8 * (2 * d + 6)
    plan = Plan(fluid, walls, memory, steps_needed(scene))
    if allow_large:
        return plan
    free = available_memory()
    if memory > MEMORY_SHARE * free:
        key = "output.grid.spacing" if 2 * grid * 8 * (2 * d + 6) > memory else "discretisation.dx"
        raise SceneError(key, f"{n:,} particles ({fluid:,} fluid, {walls:,} wall) need about "
                         f"{_size(memory)} on the {engine.name} engine"
                         + (f" with an output grid of {grid:,} points" if grid else "")
                         + f", and {_size(free)} is available: {way_out}")
    if steps and plan.steps > MAX_STEPS:
        raise SceneError("time.dt" if not isinstance(scene.time.dt, str) else "time.cfl",
                         f"t_end = {scene.scene.t_end:g} s takes at least {plan.steps:.3g} steps, more than the "
                         f"limit of {MAX_STEPS:.0e} (dt = {scene.scene.t_end / plan.steps:.3g} s): check time.dt, "
                         f"time.cfl and scene.t_end, or --allow-large to run it anyway")
    return plan


def _size(nbytes: float) -> str:
    for unit, scale in (("TiB", 2**40), ("GiB", 2**30), ("MiB", 2**20)):
        if nbytes >= scale:
            return f"{nbytes / scale:.1f} {unit}"
    return f"{nbytes / 2**10:.0f} KiB"
