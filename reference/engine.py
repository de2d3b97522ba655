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
from sph.core.budget import WorkBook, fluid_dot, power_sums, scene_work_terms
from sph.core.protocol import Evaluation
from sph.core.scene import Scene, Viscosity
from sph.core.state import State, ball_count, state_bytes
from sph.reference import forces
from sph.reference.correction import correction_matrices, corrected_pairs
from sph.reference.density import (continuity_rate, diffusion_antuono, diffusion_fourtakas, diffusion_molteni,
                                   summation_density)
from sph.reference.eos import tait_pressure
from sph.reference.forces import Fields
from sph.reference.integrate import INTEGRATORS
from sph.reference.interpolate import interpolate
from sph.reference.kernels import make_kernel
from sph.reference.pairs import CHUNK_BYTES, Pairs, find_pairs
from sph.reference.shifting import shift_sun2017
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


def pressure_term(formulation: str, corrected: bool = False) -> Term:
    """The pressure term of the scene's formulation (sph.core.registry.FORMULATIONS); with kernel
    correction its gradW_ij is L_i gradW_ij (ReferenceEngine.accelerations)."""
    grad = "L_i gradW_ij (kernel correction, Bonet & Lok 1999)" if corrected else "gradW_ij"
    if formulation == "lecture":
        return Term("pressure", f"f_i = -sum_j 1/2 (p_i V_i + p_j V_j) {grad} (lecture step 3); a_i = f_i / rho_i.",
                    partial(forces.pressure_lecture))
    if formulation == "monaghan":
        return Term("pressure", f"a_i = -sum_j m_j (p_i/rho_i^2 + p_j/rho_j^2) {grad} (Monaghan 1992, eq. 3.3).",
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
    start = effects.velocity_damping
    terms = []
    if effects.gravity is not None:
        ramp = effects.gravity_ramp
        formula = "f_i = rho_i g, so a_i = g (lecture step 3, first term)" + (
            f"; during the damped start g ramps up over {ramp:g} s (Adami et al. 2012)." if ramp else ".")
        terms.append(Term("gravity", formula, partial(forces.gravity, g=np.asarray(effects.gravity.g, dtype=float),
                                                      ramp=ramp), pairwise=False))
    if effects.pressure is not None:
        terms.append(pressure_term(disc.formulation, effects.kernel_correction is not None))
    if effects.viscosity is not None:
        terms.append(viscosity_term(effects.viscosity, disc.formulation, scene.c0, disc.h))
    if start is not None:
        terms.append(Term("damped_start", f"a_i = -zeta(t) v_i, zeta = {start.rate:g}/s x (1 + cos(pi t/T))/2 until "
                          f"T = {start.duration:g} s (the damped start).",
                          partial(forces.velocity_damping, rate=start.rate, duration=start.duration), pairwise=False))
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
        self.ramp = scene.effects.gravity_ramp  # the gravity ramp's duration T, or None
        self.continuity = disc.density == "continuity"
        self.last_rho: np.ndarray | None = None  # density of the latest acceleration, in state order
        self.last_pairs: Pairs | None = None  # with shifting: the latest acceleration's pairs, until the step's shift
        self.book = WorkBook(scene_work_terms(scene.effects, scene.walls is not None))  # the energy budget (sph/core/budget.py)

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
        """The state, every pair's i, j, x_ij, r, W, grad W and a term's temporaries, the search chunks;
        with particle shifting a second pair set (the acceleration's, kept for the step's shift while
        the continuity density finds its own)."""
        d = self.scene.dim
        pairs = n * ball_count(d, self.kernel.support, self.scene.discretisation.dx)
        sets = 2 if self.scene.effects.particle_shifting is not None else 1
        return int(state_bytes(n, d) + sets * pairs * 8 * (6 + 4 * d) + CHUNK_BYTES)

    def find_pairs(self, state: State) -> Pairs:
        """Lecture step 1, the neighbours: every pair closer than the kernel's support (minimum image)."""
        return find_pairs(state.x, self.kernel, self.box)

    def gravity_at(self, t: float) -> np.ndarray:
        """g at time t: the scene's, times the gravity ramp's factor during a damped start."""
        return forces.gravity_ramp(t, self.ramp) * self.g

    def density_and_pressure(self, pairs: Pairs, state: State) -> tuple[np.ndarray, np.ndarray]:
        """Lecture steps 1-2: summation density (or, with continuity density, the state's own), and
        the Tait pressure (0 without a pressure effect)."""
        rho = state.rho.copy() if self.continuity else summation_density(pairs, state.m)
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
        if self.adami and np.any(state.is_wall):
            rho, p, v = adami_model(pairs, state.is_wall, rho, p, v, self.gravity_at(state.t),
                                    self.scene.effects.pressure, self.scene.fluid.rho0, self.scene.k)
        return rho, p, v

    @property
    def adami(self) -> bool:
        return self.scene.walls is not None and self.scene.walls.model == "adami"

    def pair_density_rate(self, pairs: Pairs, state: State, rho: np.ndarray,
                          diffusion: np.ndarray | None = None) -> np.ndarray | None:
        """d rho_i/dt with continuity density (None with summation): the continuity equation with the
        walls at rest, plus the scene's density diffusion (``diffusion``, where the caller has it). Adami
        walls take their density from the wall model at every evaluation, so theirs is not advanced."""
        if not self.continuity:
            return None
        drho = continuity_rate(pairs, state.m, at_rest(state.is_wall, state.v))
        if diffusion is None:
            diffusion = self.density_diffusion(pairs, state, rho)
        if diffusion is not None:
            drho += diffusion
        if self.adami:
            drho[state.is_wall] = 0.0
        return drho

    def density_diffusion(self, pairs: Pairs, state: State, rho: np.ndarray) -> np.ndarray | None:
        """D_i, the scene's density diffusion (delta-SPH) term of d rho_i/dt; None without one."""
        diffusion = self.scene.effects.density_diffusion
        if diffusion is None:
            return None
        scene, h, V = self.scene, self.scene.discretisation.h, state.m / rho
        if diffusion.model == "molteni":
            return diffusion_molteni(pairs, rho, V, state.is_wall, diffusion.delta, h, scene.c0)
        if diffusion.model == "fourtakas":
            return diffusion_fourtakas(pairs, rho, V, state.is_wall, diffusion.delta, h, scene.c0,
                                       self.gravity_at(state.t), scene.fluid.rho0, scene.k,
                                       scene.effects.pressure.gamma)
        if diffusion.model == "antuono":
            return diffusion_antuono(pairs, rho, V, state.is_wall, diffusion.delta, h, scene.c0)
        raise ValueError(f"the reference engine has no density diffusion {diffusion.model!r}; "
                         f"registered: {', '.join(registry.DIFFUSION_MODELS)}")

    def accelerations(self, pairs: Pairs, fields: Fields) -> dict[str, np.ndarray]:
        """Lecture step 3: every force term's acceleration of every particle [m/s^2], by term name.

        Where ``fields`` carries correction matrices (``ReferenceEngine.fields`` sets them when the scene
        corrects the kernel) the pressure term takes L_i gradW_ij (reference/correction.py), L_i from all of the
        particle's pairs; ``pairs`` may be a subset (sph explain's pieces)."""
        corrected = corrected_pairs(pairs, fields.L) if fields.L is not None else pairs
        return {term.name: term.function(corrected if term.name == "pressure" else pairs, fields)
                for term in self.terms}

    def evaluate(self, state: State) -> Evaluation:
        """Lecture steps 1-3 at the state's x and v. Pure: the state is not changed."""
        return self._evaluate(state)[0]

    def _evaluate(self, state: State) -> tuple[Evaluation, Pairs, Fields]:
        """``evaluate``, with the pairs and the fields it used (for the energy budget's wall term)."""
        pairs, rho, p, v, fill = self._steps_1_2(state)
        fields = self.fields(pairs, state, rho, p, v)
        terms = self.accelerations(pairs, fields)
        a = sum(terms.values()) if terms else np.zeros_like(state.x)
        a = np.where(state.is_wall[:, None], 0.0, a)  # walls do not move
        ev = Evaluation(rho=rho, p=p, a=a, terms=terms, pairs=len(pairs),
                        drho=self.pair_density_rate(pairs, state, rho), fill=fill)
        return ev, pairs, fields

    def densities(self, state: State) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """rho, p and fill of ``evaluate`` without the forces: what an output's diagnostics read."""
        _, rho, p, _, fill = self._steps_1_2(state)
        return rho, p, fill

    def _steps_1_2(self, state: State):
        """The pairs, steps 1-2 with the wall model's (rho, p, v) and the kernel completeness
        S_i = sum_j m_j W_ij / rho0: what ``evaluate`` and ``densities`` share."""
        self.check_size(state.n)
        pairs = self.find_pairs(state)
        rho, p = self.density_and_pressure(pairs, state)
        rho, p, v = self.walls(pairs, state, rho, p)
        return pairs, rho, p, v, summation_density(pairs, state.m) / self.scene.fluid.rho0

    def fields(self, pairs: Pairs, state: State, rho: np.ndarray, p: np.ndarray, v: np.ndarray) -> Fields:
        """The inputs of step 3, with the correction matrices L_i where the scene corrects the kernel."""
        f = Fields(state.m, rho, p, v, state.t)
        if self.scene.effects.kernel_correction is not None:
            f.L = correction_matrices(pairs, f.V, state.is_wall)
        return f

    def acceleration(self, state: State) -> np.ndarray:
        """Steps 1-3 for the integrator; the energy budget is given each term's share."""
        ev, pairs, fields = self._evaluate(state)
        self.last_rho = ev.rho  # for the run driver's watchdog
        if self.scene.effects.particle_shifting is not None:  # for the step's shift (memory: one pair set more)
            self.last_pairs = pairs
        fluid = state.fluid
        shares = self.nonconservative(ev.terms, state.t)
        if "walls" in self.book.terms:
            corrected = corrected_pairs(pairs, fields.L) if fields.L is not None else pairs
            shares["walls"] = forces.wall_pressure(corrected, fields, state.is_wall,
                                                   self.scene.discretisation.formulation == "lecture")
        self.book.forces({name: power_sums(state.m, fluid, a_k, state.v, ev.a) for name, a_k in shares.items()})
        return ev.a

    def nonconservative(self, terms: dict[str, np.ndarray], t: float) -> dict[str, np.ndarray]:
        """The accelerations whose work the energy budget books: the viscosity term, and the damped
        start's (its damping term, and the gravity its ramp holds back, (f(t) - 1) g)."""
        out = {}
        if "viscosity" in terms:
            out["viscosity"] = terms["viscosity"]
        if self.scene.effects.damped_start is not None:
            held_back = self.gravity_at(t) - self.g
            damping = terms["damped_start"] if "damped_start" in terms else np.zeros_like(terms["gravity"])
            out["damped_start"] = damping + held_back
        return out

    def density_rate(self, state: State) -> np.ndarray:
        """d rho_i/dt at the state as it is (continuity density): the integrators call it with the
        updated velocity (reference/integrate.py says why). The energy budget is given the power
        sum_i m_i (p_i / rho_i^2) D_i of the diffusion (its internal energy)."""
        pairs = self.find_pairs(state)
        diffusion = self.density_diffusion(pairs, state, state.rho)
        if diffusion is not None:
            _, p = self.density_and_pressure(pairs, state)
            self.book.density_rate(float(np.sum((state.m * p / state.rho**2 * diffusion)[state.fluid])))
        return self.pair_density_rate(pairs, state, state.rho, diffusion)

    def shift(self, state: State, dt: float, pairs: Pairs | None = None) -> np.ndarray:
        """The displacement dr_i the scene's particle shifting gives each particle after a step of dt that
        ends at this state (reference/shifting.py), its sums over ``pairs`` (default: the state's own);
        zeros without shifting."""
        shifting = self.scene.effects.particle_shifting
        if shifting is None:
            return np.zeros_like(state.x)
        return shift_sun2017(self.find_pairs(state) if pairs is None else pairs, state.m / self.scene.fluid.rho0,
                             state.is_wall, shifting.coefficient, state.max_fluid_speed, dt,
                             self.scene.discretisation.dx)

    def step_shift(self, state: State, dt: float) -> np.ndarray:
        """The shift after a step of dt just integrated: its sums over the pairs of the step's last force
        evaluation, at x^(n+1) for leapfrog (its a^(n+1)) and at x^n for the Euler schemes (as the fast
        engine takes them in its forces pass; docs/physics.md, particle shifting)."""
        pairs, self.last_pairs = self.last_pairs, None
        return self.shift(state, dt, pairs)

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
        """Lecture steps 1-5: one time step of size dt with the scene's integrator, then the scene's
        particle shifting (not the lecture's)."""
        self.integrator(state, dt, self.acceleration, self.density_rate if self.continuity else None, self.wrap,
                        self.book)
        if self.scene.effects.particle_shifting is not None:
            dr = self.step_shift(state, dt)
            self.book.shifted(-fluid_dot(state.m, state.fluid, dr, np.broadcast_to(self.g, dr.shape)))
            state.x += dr
            self.wrap(state.x)
        state.t += dt
        state.step += 1

    def interpolate(self, state: State, points: np.ndarray, shepard: bool = True) -> dict[str, np.ndarray]:
        """Lecture step 6: velocity, density and pressure at ``points`` from the fluid particles."""
        rho, p, _ = self.densities(state)
        fluid = state.fluid
        fields = {"velocity": state.v[fluid], "density": rho[fluid], "pressure": p[fluid]}
        return interpolate(points, state.x[fluid], state.m[fluid] / rho[fluid], fields,
                           self.kernel, self.box, shepard)
