"""The reference engine: one lecture time step (section 14.3), readable and O(N^2).

``evaluate`` is steps 1-3 in four named public steps, each callable on its own (``sph explain``
does): ``find_pairs``, ``density_and_pressure``, ``walls`` (the wall model) and ``accelerations``
(the force terms). ``step`` adds 4-5 through the scene's integrator, ``interpolate`` is step 6. The
force terms are a list assembled from the scene's effects, so an effect the scene does not name is
never computed (docs/architecture.md, effects).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import partial

import numpy as np

from sph.core import registry
from sph.core.protocol import Evaluation
from sph.core.scene import Scene, Viscosity
from sph.core.state import State, ball_count, state_bytes
from sph.reference import forces
from sph.reference.density import summation_density
from sph.reference.eos import tait_pressure
from sph.reference.forces import Fields
from sph.reference.integrate import INTEGRATORS
from sph.reference.interpolate import interpolate
from sph.reference.kernels import make_kernel
from sph.reference.pairs import CHUNK_BYTES, Pairs, find_pairs
from sph.reference.walls import adami_model, at_rest


class TooManyParticles(ValueError):
    """The O(N^2) engine refuses sizes that would take too long; the message says why."""


@dataclass(frozen=True)
class Term:
    """One force term of lecture step 3: the effect it belongs to, its equation in the lecture's
    notation, and ``function(pairs, fields)``, the acceleration a_i of every particle [m/s^2] (a
    reference/forces.py function with the scene's parameters bound). ``pairwise`` is False for a body
    force, which sums over no pairs."""
    name: str
    formula: str
    function: partial  # (pairs, fields) -> a, shape (n, d)
    pairwise: bool = True


def pressure_term(formulation: str) -> Term:
    """The pressure term of the scene's formulation (sph.core.registry.FORMULATIONS)."""
    if formulation == "lecture":
        return Term("pressure", "f_i = -sum_j 1/2 (p_i V_i + p_j V_j) gradW_ij (lecture step 3); a_i = f_i / rho_i.",
                    partial(forces.pressure_lecture))
    if formulation == "monaghan":
        return Term("pressure", "a_i = -sum_j m_j (p_i/rho_i^2 + p_j/rho_j^2) gradW_ij (Monaghan 1992, eq. 3.3).",
                    partial(forces.pressure_monaghan))
    raise ValueError(f"the reference engine has no pressure term for the formulation {formulation!r}; "
                     f"registered: {', '.join(registry.FORMULATIONS)}")


def viscosity_term(viscosity: Viscosity, formulation: str, c0: float, h: float) -> Term:
    """The viscosity term of the scene's model (sph.core.registry.VISCOSITY_MODELS).

    The Laplacian model takes the lecture's averaged form in the lecture formulation and the
    momentum-conserving form (symmetric in V_i V_j) in the monaghan one, which promises momentum for
    any masses."""
    model, mu = viscosity.model, viscosity.mu
    if model == "laplacian" and formulation == "lecture":
        return Term("viscosity", "f_i = sum_j mu/2 (v_j V_j - v_i V_i) lapW_ij (lecture step 3, last term); "
                    "a_i = f_i / rho_i.", partial(forces.viscosity_laplacian, mu=mu))
    if model == "laplacian":
        return Term("viscosity", "a_i = mu/rho_i sum_j V_j (v_j - v_i) lapW_ij (Mueller, Charypar & Gross 2003).",
                    partial(forces.viscosity_laplacian_symmetric, mu=mu))
    if model == "morris":
        return Term("viscosity", "a_i = sum_j m_j (mu_i + mu_j)/(rho_i rho_j) (x_ij . gradW_ij)/(r_ij^2 + 0.01 h^2) "
                    "v_ij.", partial(forces.viscosity_morris, mu=mu, h=h))
    if model == "artificial":
        return Term("viscosity", "a_i = -sum_j m_j Pi_ij gradW_ij, Pi_ij = -alpha c0 mu_ij / rho_ij for "
                    "v_ij . x_ij < 0 (else 0).",
                    partial(forces.viscosity_artificial, alpha=viscosity.alpha, c0=c0, h=h))
    raise ValueError(f"the reference engine has no viscosity term for the model {model!r}; "
                     f"registered: {', '.join(registry.VISCOSITY_MODELS)}")


def force_terms(scene: Scene) -> list[Term]:
    """The scene's force terms, in the order of lecture step 3 (gravity, pressure, viscosity)."""
    effects, disc = scene.effects, scene.discretisation
    terms = []
    if effects.gravity is not None:
        terms.append(Term("gravity", "f_i = rho_i g, so a_i = g (lecture step 3, first term).",
                          partial(forces.gravity, g=np.asarray(effects.gravity.g, dtype=float)), pairwise=False))
    if effects.pressure is not None:
        terms.append(pressure_term(disc.formulation))
    if effects.viscosity is not None:
        terms.append(viscosity_term(effects.viscosity, disc.formulation, scene.c0, disc.h))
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
        if scene.time.integrator not in INTEGRATORS:
            raise ValueError(f"the reference engine has no integrator {scene.time.integrator!r}; "
                             f"reference/integrate.py has {', '.join(INTEGRATORS)}")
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
            f"processed in 256 MiB chunks)")

    def memory_bytes(self, n: int) -> int:
        """The state, every pair's i, j, x_ij, r, W, grad W and a term's temporaries, the search chunks."""
        d = self.scene.dim
        pairs = n * ball_count(d, self.kernel.support, self.scene.discretisation.dx)
        return int(state_bytes(n, d) + pairs * 8 * (6 + 4 * d) + CHUNK_BYTES)

    def find_pairs(self, state: State) -> Pairs:
        """Lecture step 1, the neighbours: every pair closer than the kernel's support (minimum image)."""
        return find_pairs(state.x, self.kernel, self.box)

    def density_and_pressure(self, pairs: Pairs, state: State) -> tuple[np.ndarray, np.ndarray]:
        """Lecture steps 1-2: summation density, and the Tait pressure (0 without a pressure effect)."""
        rho = summation_density(pairs, state.m)
        p = np.zeros_like(rho)
        pressure = self.scene.effects.pressure
        if pressure is not None:
            p = tait_pressure(rho, self.scene.fluid.rho0, self.scene.k, pressure.gamma,
                              pressure.background, pressure.clamp_negative)
        return rho, p

    def walls(self, pairs: Pairs, state: State, rho: np.ndarray, p: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The wall model: (rho, p, v) as the force terms see them. Walls are at rest; with Adami walls
        their pressure, density and no-slip velocity come from the fluid (reference/walls.py)."""
        v = at_rest(state.is_wall, state.v)
        if self.scene.walls is not None and self.scene.walls.model == "adami" and np.any(state.is_wall):
            rho, p, v = adami_model(pairs, state.is_wall, rho, p, v, self.g, self.scene.effects.pressure,
                                    self.scene.fluid.rho0, self.scene.k)
        return rho, p, v

    def accelerations(self, pairs: Pairs, fields: Fields) -> dict[str, np.ndarray]:
        """Lecture step 3: every force term's acceleration of every particle [m/s^2], by term name."""
        return {term.name: term.function(pairs, fields) for term in self.terms}

    def evaluate(self, state: State) -> Evaluation:
        """Lecture steps 1-3 at the state's x and v. Pure: the state is not changed."""
        self.check_size(state.n)
        pairs = self.find_pairs(state)
        rho, p = self.density_and_pressure(pairs, state)
        rho, p, v = self.walls(pairs, state, rho, p)
        terms = self.accelerations(pairs, Fields(state.m, rho, p, v))
        a = sum(terms.values()) if terms else np.zeros_like(state.x)
        a = np.where(state.is_wall[:, None], 0.0, a)  # walls do not move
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
