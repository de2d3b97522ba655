"""The energy budget: the work each non-conservative term does on the fluid, booked as it is applied.

The semi-discrete system of gravity, the pressure term and summation (or continuity) density
conserves E = kinetic + gravitational + internal (docs/physics.md, the energy budget); every other
term moves energy in or out, and the budget books what it moved:

    E(t) - E(0) = W_viscosity + W_damped_start + W_walls + W_diffusion + W_shifting + residual

- ``viscosity``: W = sum over kicks of c dt sum_i m_i a_i^visc . (v_i + c dt a_i / 2), the term's
  share of the kinetic energy change of the kick v_i += c dt a_i (exact: the shares of all terms add
  up to the kick's change to round-off, for any integrator, since every kick is linear in a).
- ``damped_start``: the same for the damping -zeta(t) v_i and for the gravity the ramp holds back,
  (f(t) - 1) g (the gravitational energy is that of the full g).
- ``walls``: the same for the wall particles' own share of the pressure term on the fluid, the
  p_j / rho_j^2 half of a fluid-wall pair (-sum_{j wall} m_j p_j / rho_j^2 gradW_ij; in the lecture
  formulation its 1/2 p_j V_j / rho_i): the p_i half is the fluid's internal energy, this half belongs
  to no energy of the fluid, and the wall model (dummy or Adami) sets p_j. Walls at rest do no work
  in the continuum; this is how much the discrete wall does.
- ``diffusion``: W = sum over density updates of c dt sum_i m_i (p_i / rho_i^2) D_i, the internal
  energy that delta-SPH's diffusion D_i adds (de_i = p_i / rho_i^2 d rho_i).
- ``shifting``: the gravitational energy change -sum_i m_i g . dr_i of the shift dr_i (with
  continuity density the shift leaves rho, so that is all of it; with summation density the shift also
  changes the density, and that internal energy change stays in the residual).

The residual is what the budget does not book: the time integration's error, the asymmetry of a
corrected kernel, and with summation density a shift's change of the density. Only scalars are kept between calls (sums over the fluid), so the
book does not depend on the particle order and a checkpoint carries it as a few numbers.
"""

from __future__ import annotations

import numpy as np

FORCE_TERMS = ("viscosity", "damped_start", "walls")  # work booked at the kicks
TERMS = FORCE_TERMS + ("diffusion", "shifting")


def fluid_dot(m: np.ndarray, fluid: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    """sum over fluid particles of m_i a_i . b_i [per unit depth^(3-d)]."""
    return float(np.einsum("i,ij,ij->", m[fluid], a[fluid], b[fluid]))


def power_sums(m: np.ndarray, fluid: np.ndarray, a_k: np.ndarray, v: np.ndarray, a: np.ndarray) -> tuple[float, float]:
    """(P_k, Q_k) = (sum m a_k . v, sum m a_k . a) over the fluid: what ``WorkBook.forces`` takes per term."""
    return fluid_dot(m, fluid, a_k, v), fluid_dot(m, fluid, a_k, a)


class WorkBook:
    """The cumulative work of the scene's non-conservative terms [J per unit depth^(3-d)].

    The engine calls ``forces`` at every acceleration with two sums of each term's acceleration, the integrator
    calls ``kicked(c_dt)`` before every kick v += c_dt a and ``advanced(c_dt)`` before every density
    update rho += c_dt d rho/dt (after the engine's ``density_rate`` gave the diffusion's power), the
    engine calls ``shifted`` with the shift's energy. Between an acceleration and the kicks that use
    it only two sums per term are kept: P_k = sum m a_k . v (at the current v) and Q_k = sum m a_k . a,
    with which a kick books c_dt (P_k + c_dt Q_k / 2) and then moves P_k on by c_dt Q_k.
    """

    def __init__(self, terms: tuple[str, ...]):
        unknown = set(terms) - set(TERMS)
        if unknown:
            raise ValueError(f"no work term {sorted(unknown)}; the budget books {', '.join(TERMS)}")
        self.terms = tuple(t for t in TERMS if t in terms)
        self.work = dict.fromkeys(self.terms, 0.0)
        forces = [t for t in self.terms if t in FORCE_TERMS]
        self._power = dict.fromkeys(forces, 0.0)  # P_k
        self._drift = dict.fromkeys(forces, 0.0)  # Q_k
        self._diffusion_power = 0.0          # sum m p/rho^2 D of the latest density rate

    def forces(self, sums: dict[str, tuple[float, float]]) -> None:
        """A new acceleration a: for each of the book's force terms k, (P_k, Q_k) = (sum m a_k . v,
        sum m a_k . a) over the fluid at the current v (``power_sums``; the fast engine's own loop)."""
        for name in self._power:
            self._power[name], self._drift[name] = sums[name]

    def kicked(self, c_dt: float) -> None:
        """Book the kick v += c_dt a about to be made with the latest acceleration."""
        for name in self._power:
            self.work[name] += c_dt * (self._power[name] + 0.5 * c_dt * self._drift[name])
            self._power[name] += c_dt * self._drift[name]

    def density_rate(self, diffusion_power: float) -> None:
        """The power sum_i m_i (p_i / rho_i^2) D_i of the density rate just computed."""
        self._diffusion_power = diffusion_power

    def advanced(self, c_dt: float) -> None:
        """Book the density update rho += c_dt d rho/dt made with the latest density rate."""
        if "diffusion" in self.work:
            self.work["diffusion"] += c_dt * self._diffusion_power

    def shifted(self, energy: float) -> None:
        """Book the energy a particle shift changed."""
        self.work["shifting"] += energy

    def state(self) -> np.ndarray:
        """Everything the book carries, as one array (a checkpoint's)."""
        sums = [self.work[t] for t in self.terms]
        sums += [v for name in self._power for v in (self._power[name], self._drift[name])]
        return np.array(sums + [self._diffusion_power])

    def restore(self, values: np.ndarray) -> None:
        """Take back what ``state`` gave."""
        expected = len(self.terms) + 2 * len(self._power) + 1
        if values.shape != (expected,) or not np.all(np.isfinite(values)):
            raise ValueError(f"checkpoint: the energy budget holds {values.shape[0] if values.ndim == 1 else values.shape} "
                             f"values, finite: {bool(np.all(np.isfinite(values)))}; this scene's holds {expected} finite")
        k = len(self.terms)
        self.work = dict(zip(self.terms, map(float, values[:k])))
        for n, name in enumerate(self._power):
            self._power[name], self._drift[name] = float(values[k + 2 * n]), float(values[k + 2 * n + 1])
        self._diffusion_power = float(values[-1])


def scene_work_terms(effects, has_walls: bool) -> tuple[str, ...]:
    """The terms whose work a scene books: its effects' (sph.core.scene.Effects), and with wall particles
    and a pressure the walls' pressure."""
    terms = []
    if effects.viscosity is not None:
        terms.append("viscosity")
    if effects.damped_start is not None:
        terms.append("damped_start")
    if has_walls and effects.pressure is not None:
        terms.append("walls")
    if effects.density_diffusion is not None:
        terms.append("diffusion")
    if effects.particle_shifting is not None:
        terms.append("shifting")
    return tuple(terms)
