"""Probes: the fluid's pressure, velocity and density at fixed points, sampled over time.

Each ``[[output.probe]]`` is sampled every ``every`` seconds of simulated time (the run driver shortens
the step that would pass a sample time, so the step lands on it) by Shepard interpolation of the fluid
particles, A(x) = sum_j A_j V_j W(x - x_j) / sum_j V_j W(x - x_j) (lecture step 6, normalised), the
engine's own ``interpolate``. Samples are kept raw: never smoothed. A point on a closed wall face
(within dx/2 of it, or inside the wall) is moved h into the fluid along the face's normal, where the
fluid's kernel sum is full; the CSV says where it sampled. The Shepard sum itself is written beside
the fields: near 1 in the fluid, small where the probe is dry.

probes/NAME.csv: comment lines (#) with the probe, then a header row ``t [s], p [Pa], vx [m/s], ...``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sph.core.scene import AXES, Scene
from sph.core.state import State
from sph.driver.output import write_text

UNITS = {"p": "Pa", "rho": "kg/m^3", "v": "m/s"}


@dataclass(frozen=True)
class ProbePoint:
    """One probe as used: its name, the point asked for and the point sampled, fields and interval."""
    name: str
    asked: tuple[float, ...]
    point: tuple[float, ...]
    fields: tuple[str, ...]
    every: float

    def columns(self, dim: int) -> list[str]:
        """The CSV's columns after t: the fields in the order asked, velocity by component, then the
        Shepard sum."""
        out = []
        for f in self.fields:
            out += [f"v{AXES[a]} [m/s]" for a in range(dim)] if f == "v" else [f"{f} [{UNITS[f]}]"]
        return out + ["shepard [-]"]


def off_the_walls(scene: Scene, point: tuple[float, ...]) -> tuple[float, ...]:
    """The point moved h into the fluid along the normal of every closed container face it lies on
    (within dx/2) or beyond (inside the wall layers)."""
    walls = scene.walls
    if walls is None or walls.container is None:
        return point
    c, dx, h = walls.container, scene.discretisation.dx, scene.discretisation.h
    moved = list(point)
    for a in range(scene.dim):
        if scene.periodic[a]:
            continue
        if f"-{AXES[a]}" not in c.open and point[a] <= c.lower[a] + 0.5 * dx:
            moved[a] = c.lower[a] + h
        elif f"+{AXES[a]}" not in c.open and point[a] >= c.upper[a] - 0.5 * dx:
            moved[a] = c.upper[a] - h
    return tuple(moved)


def probe_points(scene: Scene) -> list[ProbePoint]:
    return [ProbePoint(p.name or f"probe_{k}", tuple(p.point), off_the_walls(scene, tuple(p.point)),
                       tuple(p.fields), p.every) for k, p in enumerate(scene.output.probe)]


class Probes:
    """The probes of a run: their next sample times and every sample taken (a checkpoint carries both)."""

    def __init__(self, scene: Scene):
        self.scene = scene
        self.points = probe_points(scene)
        self.next = [0.0 for _ in self.points]  # the first sample at t = 0
        self.samples: list[list[list[float]]] = [[] for _ in self.points]

    def __bool__(self) -> bool:
        return bool(self.points)

    def next_time(self) -> float:
        return min(self.next) if self.points else math.inf

    def due(self, t: float) -> list[int]:
        eps = 1e-9 * self.scene.scene.t_end
        return [k for k, t_k in enumerate(self.next) if t >= t_k - eps]

    def sample(self, eng, state: State) -> None:
        """Sample every probe whose time has come, at the state's time, and schedule its next sample."""
        due = self.due(state.t)
        if not due:
            return
        points = np.array([self.points[k].point for k in due], dtype=float)
        values = eng.interpolate(state, points, shepard=True)
        for row, k in enumerate(due):
            probe = self.points[k]
            line = [float(state.t)]
            for f in probe.fields:
                if f == "v":
                    line += [float(c) for c in values["velocity"][row]]
                else:
                    line.append(float(values["pressure" if f == "p" else "density"][row]))
            line.append(float(values["shepard"][row]))
            self.samples[k].append(line)
            self.next[k] += probe.every * max(1, math.floor((state.t - self.next[k]) / probe.every + 1 + 1e-9))

    def state(self) -> dict:
        """What a checkpoint keeps (JSON), as it is now (the series go on growing)."""
        return {"next": list(self.next), "samples": self.copy_samples()}

    def restore(self, data: dict) -> None:
        """Take back what ``state`` gave; ValueError if it does not fit the scene's probes."""
        try:
            if len(data["next"]) != len(self.points) or len(data["samples"]) != len(self.points):
                raise ValueError
            self.next = [float(t) for t in data["next"]]
            self.samples = [[[float(c) for c in row] for row in series] for series in data["samples"]]
        except (KeyError, TypeError, ValueError):
            raise ValueError("the checkpoint's probe series are missing or do not match the scene's probes") from None

    def copy_samples(self) -> list[list[list[float]]]:
        """The series as they are now (a sample, once taken, is not changed: its rows are shared)."""
        return [list(series) for series in self.samples]

    def write(self, folder: Path, samples: list[list[list[float]]] | None = None) -> list[Path]:
        """probes/NAME.csv for every probe, each rewritten whole (atomically) from ``samples`` (default:
        the samples so far)."""
        out, dim = [], self.scene.dim
        for probe, series in zip(self.points, self.samples if samples is None else samples):
            moved = "" if probe.point == probe.asked else f" (asked {list(probe.asked)}: on a wall face, moved h into the fluid)"
            lines = [f"# probe {probe.name} of scene {self.scene.scene.name}",
                     f"# point {list(probe.point)} m{moved}",
                     f"# every {probe.every:g} s; Shepard interpolation of the fluid, not smoothed",
                     ", ".join(["t [s]"] + probe.columns(dim))]
            lines += [", ".join(f"{c:.10g}" for c in row) for row in series]
            path = folder / "probes" / f"{probe.name}.csv"
            write_text(path, "\n".join(lines) + "\n")
            out.append(path)
        return out

    def arrays(self) -> dict[str, dict[str, np.ndarray]]:
        """Each probe's series as arrays by column name (t, p, vx, ..., shepard)."""
        out = {}
        for probe, series in zip(self.points, self.samples):
            table = np.array(series, dtype=float).reshape(-1, len(probe.columns(self.scene.dim)) + 1)
            names = ["t"] + [c.split(" ")[0] for c in probe.columns(self.scene.dim)]
            out[probe.name] = {name: table[:, k] for k, name in enumerate(names)}
        return out

    def summary(self) -> dict[str, dict]:
        """metrics.json's probe figures: the point, the count, and per field min, max, mean and the time
        of its largest value (the peak impact pressure and when)."""
        out = {}
        for probe, (name, series) in zip(self.points, self.arrays().items()):
            figures: dict = {"point": list(probe.point), "asked": list(probe.asked), "samples": len(series["t"]),
                             "every": probe.every}
            for column, values in series.items():
                if column == "t" or not len(values):
                    continue
                k = int(np.argmax(values))
                figures[column] = {"min": float(values.min()), "max": float(values.max()),
                                   "mean": float(values.mean()), "t_of_max": float(series["t"][k])}
            out[name] = figures
        return out
