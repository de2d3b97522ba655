"""The engine cross-check: the reference and the fast engine on the same state must agree.

One evaluation: density, pressure and acceleration of the fluid (and, with continuity density,
d rho/dt of every particle, and with particle shifting the shift of one step) to rtol 1e-10, with an absolute tolerance of 1e-10 times the field's
largest magnitude (a component that cancels to ~0 cannot carry a relative error). Fifty steps:
positions to 1e-8 relative to the domain size, an evolved density to 1e-8 of rho0, and the work the
energy budget booked for each non-conservative term (sph/core/budget.py) to 1e-8 of the larger of that
work and the final kinetic energy. Particles are matched by id, since the fast engine reorders them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sph.core.scene import Scene
from sph.core.state import State, make_state
from sph.driver.engines import make_engine
from sph.driver.preflight import preflight
from sph.driver.run import time_step

RTOL_EVALUATION = 1e-10
RTOL_POSITIONS = 1e-8


@dataclass
class CrossCheck:
    """Worst disagreements (in units of the tolerance's scale) and whether each is within bound."""
    rho: float
    p: float
    a: float
    positions: float
    steps: int
    particles: int
    drho: float = 0.0       # d rho/dt at the evaluation (continuity density)
    density: float = 0.0    # the evolved density after the steps, relative to rho0 (continuity density)
    shift: float = 0.0      # the particle shift of one step at the evaluated state (particle shifting)
    work: float = 0.0       # the energy budget's work after the steps (non-conservative terms)

    @property
    def evaluation(self) -> float:
        return max(self.rho, self.p, self.a, self.drho, self.shift)

    @property
    def passed(self) -> bool:
        return self.evaluation <= RTOL_EVALUATION and max(self.positions, self.density, self.work) <= RTOL_POSITIONS

    def as_dict(self) -> dict:
        return {"rho": self.rho, "p": self.p, "a": self.a, "drho": self.drho, "positions": self.positions,
                "density": self.density, "shift": self.shift, "work": self.work, "steps": self.steps, "particles": self.particles,
                "passed": self.passed}


def field_error(reference: np.ndarray, fast: np.ndarray, floor: float = 0.0) -> float:
    """The smallest rtol for which |ref - fast| <= rtol (|ref| + scale) holds everywhere.

    scale = max(max|ref|, floor): rtol 1e-10 with an absolute tolerance of 1e-10 times the field's
    magnitude. ``floor`` is the field's physical scale, for fields that are zero up to round-off
    (the pressure of a lattice at rest is k times round-off, not zero).
    """
    scale = max(float(np.max(np.abs(reference))) if reference.size else 0.0, floor)
    if scale == 0.0:
        return 0.0 if not np.any(fast) else float("inf")
    return float(np.max(np.abs(reference - fast) / (np.abs(reference) + scale)))


def by_id(state: State, values: np.ndarray) -> np.ndarray:
    return values[np.argsort(state.id, kind="stable")]


def crosscheck(scene: Scene, state: State | None = None, steps: int = 50, dt: float | None = None) -> CrossCheck:
    """Evaluate both engines on one state, then step both ``steps`` times and compare positions."""
    ref, fast = make_engine("reference", scene), make_engine("fast", scene)
    if state is None:
        preflight(scene, ref, advice="the cross-check runs the reference engine; choose a coarser "
                  "discretisation.dx", way_out="choose a coarser discretisation.dx", steps=False)
        state = make_state(scene)
    er, ef = ref.evaluate(state), fast.evaluate(state)
    fluid = state.fluid
    # physical scales: rho0; the EOS stiffness k; the pressure acceleration k / (rho0 h)
    floors = {"rho": scene.fluid.rho0, "p": scene.k,
              "a": scene.k / (scene.fluid.rho0 * scene.discretisation.h)}
    errors = {k: field_error(getattr(er, k)[fluid], getattr(ef, k)[fluid], floors[k]) for k in floors}
    if er.drho is not None:  # every particle: dummy walls evolve their density too
        errors["drho"] = field_error(er.drho, ef.drho, scene.fluid.rho0 * scene.c0 / scene.discretisation.h)
    if dt is None:
        dt = time_step(scene, state)
    shifting = scene.effects.particle_shifting
    if shifting is not None:  # scale: C U dt, the shift of a particle whose kernel is half empty, times h
        errors["shift"] = field_error(ref.shift(state, dt), fast.shift(state, dt),
                                      shifting.coefficient * state.max_fluid_speed * dt)
    s_ref, s_fast = state.copy(), state.copy()
    for _ in range(steps):
        ref.step(s_ref, dt)
        fast.step(s_fast, dt)
    size = float(np.max(np.array(scene.domain.upper) - np.array(scene.domain.lower)))
    drift = float(np.max(np.abs(by_id(s_ref, s_ref.x) - by_id(s_fast, s_fast.x)))) / size
    density = 0.0
    if s_ref.rho is not None:
        density = float(np.max(np.abs(by_id(s_ref, s_ref.rho) - by_id(s_fast, s_fast.rho)))) / scene.fluid.rho0
    return CrossCheck(rho=errors["rho"], p=errors["p"], a=errors["a"], drho=errors.get("drho", 0.0),
                      shift=errors.get("shift", 0.0), positions=drift, density=density,
                      work=work_error(s_ref, ref.book.work, fast.book.work), steps=steps, particles=state.n)


def work_error(state: State, reference: dict[str, float], fast: dict[str, float]) -> float:
    """The largest |W_ref - W_fast| over the booked terms, relative to the larger of |W_ref| and the
    state's kinetic energy (0 without booked terms)."""
    kinetic = 0.5 * float(np.sum(state.m[state.fluid] * np.sum(state.v[state.fluid] ** 2, axis=1)))
    errors = [abs(reference[k] - fast[k]) / max(abs(reference[k]), kinetic) if max(abs(reference[k]), kinetic) > 0
              else float(fast[k] != 0.0) for k in reference]
    return max(errors, default=0.0)
