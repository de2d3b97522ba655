"""The reference engine: one lecture time step (section 14.3), readable and O(N^2).

``evaluate`` runs steps 1-3 (density, pressure, force terms), ``step`` adds 4-5 through the
scene's integrator, ``interpolate`` is step 6. The force terms are a list assembled from the
scene's effects, so an effect the scene does not name is never computed (docs/architecture.md, effects).
"""

from __future__ import annotations

from functools import partial
from typing import Callable

import numpy as np

from sph.core.protocol import Evaluation
from sph.core.scene import Scene
from sph.core.state import State
from sph.reference import forces
from sph.reference.density import summation_density
from sph.reference.eos import tait_density, tait_pressure
from sph.reference.forces import Fields
from sph.reference.integrate import INTEGRATORS
from sph.reference.interpolate import interpolate
from sph.reference.kernels import make_kernel
from sph.reference.pairs import Pairs
from sph.reference.walls import adami_walls

Term = Callable[[Pairs, Fields], np.ndarray]


class TooManyParticles(ValueError):
    """The O(N^2) engine refuses sizes that would take too long; the message says why."""


def force_terms(scene: Scene) -> dict[str, Term]:
    """The scene's force terms by name, in the order of lecture step 3 (gravity, pressure, viscosity)."""
    effects, h = scene.effects, scene.discretisation.h
    terms: dict[str, Term] = {}
    if effects.gravity is not None:
        terms["gravity"] = partial(forces.gravity, g=np.asarray(effects.gravity.g, dtype=float))
    if effects.pressure is not None:
        terms["pressure"] = {"lecture": forces.pressure_lecture,
                             "monaghan": forces.pressure_monaghan}[scene.discretisation.formulation]
    visc = effects.viscosity
    if visc is not None:
        terms["viscosity"] = {
            # the lecture's averaged form in the lecture formulation; the momentum-conserving
            # (symmetric in V_i V_j) form in the monaghan one, which promises momentum for any masses
            "laplacian": lambda: partial(forces.viscosity_laplacian if scene.discretisation.formulation
                                         == "lecture" else forces.viscosity_laplacian_symmetric, mu=visc.mu),
            "morris": lambda: partial(forces.viscosity_morris, mu=visc.mu, h=h),
            "artificial": lambda: partial(forces.viscosity_artificial, alpha=visc.alpha, c0=scene.c0, h=h),
        }[visc.model]()
    return terms


class ReferenceEngine:
    """Vectorised NumPy, all pairs by brute force in chunks; for N up to MAX_PARTICLES."""

    name = "reference"
    MAX_PARTICLES = 20_000

    def __init__(self, scene: Scene):
        self.scene = scene
        disc = scene.discretisation
        self.kernel = make_kernel(disc.kernel, scene.dim, disc.h, disc.q_max)
        self.terms = force_terms(scene)
        self.integrator = INTEGRATORS[scene.time.integrator]
        periods = np.array(scene.domain.upper) - np.array(scene.domain.lower)
        self.box = np.where(scene.periodic, periods, 0.0) if any(scene.periodic) else None
        self.lower = np.array(scene.domain.lower, dtype=float)
        g = scene.effects.gravity
        self.g = np.asarray(g.g, dtype=float) if g is not None else np.zeros(scene.dim)
        self.last_rho: np.ndarray | None = None  # density of the latest acceleration, in state order

    def check_size(self, n: int) -> None:
        """Refuse N > MAX_PARTICLES with the memory and time the O(N^2) search would take."""
        if n <= self.MAX_PARTICLES:
            return
        d = self.scene.dim
        whole = n * n * 8 * (d + 2) / 2**30
        raise TooManyParticles(
            f"the reference engine is O(N^2) and takes N <= {self.MAX_PARTICLES:,}; this scene has "
            f"N = {n:,}, i.e. {n * n:.2e} pair distances a step ({whole:.1f} GiB if held at once, "
            f"processed in 256 MiB chunks). Use --engine fast")

    def pairs(self, state: State) -> Pairs:
        return Pairs(state.x, self.kernel, self.box)

    def evaluate(self, state: State) -> Evaluation:
        """Lecture steps 1-3 at the state's x and v. Pure: the state is not changed."""
        self.check_size(state.n)
        scene, pairs = self.scene, self.pairs(state)
        rho = summation_density(pairs, state.m)                       # step 1
        p = np.zeros_like(rho)
        pressure = scene.effects.pressure
        if pressure is not None:                                      # step 2
            p = tait_pressure(rho, scene.fluid.rho0, scene.k, pressure.gamma,
                              pressure.background, pressure.clamp_negative)
        v = np.where(state.is_wall[:, None], 0.0, state.v)            # walls at rest
        if scene.walls is not None and scene.walls.model == "adami" and np.any(state.is_wall):
            p_adami, v = adami_walls(pairs, state.is_wall, rho, p, v, self.g)
            if pressure is not None:  # without a pressure effect p stays 0 (no hydrostatic term either)
                p = p_adami
                if pressure.clamp_negative:
                    p = np.maximum(p, 0.0)
                rho = np.where(state.is_wall, tait_density(p, scene.fluid.rho0, scene.k, pressure.gamma,
                                                           pressure.background), rho)
        fields = Fields(state.m, rho, p, v)
        terms = {name: term(pairs, fields) for name, term in self.terms.items()}  # step 3
        a = sum(terms.values()) if terms else np.zeros_like(state.x)
        a = np.where(state.is_wall[:, None], 0.0, a)
        return Evaluation(rho=rho, p=p, a=a, terms=terms, pairs=len(pairs))

    def acceleration(self, state: State) -> np.ndarray:
        ev = self.evaluate(state)
        self.last_rho = ev.rho  # for the run driver's watchdog
        return ev.a

    def checkpoint_data(self) -> dict[str, np.ndarray]:
        """Nothing beyond the State: every step starts from scratch."""
        return {}

    def restore(self, state: State, data: dict[str, np.ndarray]) -> None:
        """Nothing to restore (see checkpoint_data)."""

    def wrap(self, x: np.ndarray) -> np.ndarray:
        """Put positions back into the domain along periodic axes."""
        if self.box is None:
            return x
        periodic = self.box > 0
        x[:, periodic] = self.lower[periodic] + np.mod(x[:, periodic] - self.lower[periodic],
                                                       self.box[periodic])
        return x

    def step(self, state: State, dt: float) -> None:
        """Lecture steps 1-5: one time step of size dt with the scene's integrator."""
        self.integrator(state, dt, self.acceleration, self.wrap)
        state.t += dt
        state.step += 1

    def interpolate(self, state: State, points: np.ndarray, shepard: bool = True) -> dict[str, np.ndarray]:
        """Lecture step 6: velocity, density and pressure at ``points`` from the fluid particles."""
        ev = self.evaluate(state)
        fluid = state.fluid
        fields = {"velocity": state.v[fluid], "density": ev.rho[fluid], "pressure": ev.p[fluid]}
        return interpolate(points, state.x[fluid], state.m[fluid] / ev.rho[fluid], fields,
                           self.kernel, self.box, shepard)
