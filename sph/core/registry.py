"""Every method the harness knows, declared once: scene validation, both engines, explain and the
studies read the names and their rules from here (one registration line per method).

A scene picks one entry of each category; a category whose scene section is absent (no
viscosity, no walls) computes nothing, like SPlisHSPlasH's "None" entries. The engines implement
every entry (tests/test_architecture.py checks that); the constants below are the only physics the
two engines share. Equations and sources: docs/physics.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class KernelMethod:
    """A radial kernel W(r) = C_d / h^d w(q), q = r/h, zero beyond its support.

    ``normalisation`` holds C_1, C_2, C_3. ``compact`` kernels vanish at q = 2; the Gaussian is cut
    at the scene's q_max (its truncated mass is reported, not renormalised)."""
    name: str
    normalisation: tuple[float, float, float]
    compact: bool
    source: str

    def support_q(self, q_max: float) -> float:
        """Support radius in units of h: 2 for the compact kernels, q_max for the Gaussian."""
        return 2.0 if self.compact else q_max

    def support(self, h: float, q_max: float) -> float:
        return self.support_q(q_max) * h

    def norm(self, dim: int, h: float) -> float:
        """sigma_d = C_d / h^d."""
        return self.normalisation[dim - 1] / h**dim

    def value(self, r: np.ndarray, dim: int, h: float, q_max: float) -> np.ndarray:
        """W(r), for what the particle state needs before any engine exists (the rest mass).

        The engines keep their own W, W' and W'' (written independently, checked against each
        other and against the identities by the kernel_identities case)."""
        q = np.asarray(r, dtype=float) / h
        s = np.maximum(1.0 - 0.5 * q, 0.0)
        if self.name == "gaussian":
            w = np.exp(-q * q)
        elif self.name == "cubic_spline":
            w = np.where(q < 1.0, 1.0 - 1.5 * q**2 + 0.75 * q**3, 0.25 * np.maximum(2.0 - q, 0.0) ** 3)
        elif self.name == "wendland_c2":
            w = s**3 * (1.5 * q + 1.0) if dim == 1 else s**4 * (2.0 * q + 1.0)
        elif self.name == "wendland_c4":
            w = (s**5 * (2.0 * q**2 + 2.5 * q + 1.0) if dim == 1
                 else s**6 * (35.0 / 12.0 * q**2 + 3.0 * q + 1.0))
        else:
            raise ValueError(f"no value function for kernel {self.name!r}")
        return np.where(q < self.support_q(q_max), self.norm(dim, h) * w, 0.0)


@dataclass(frozen=True)
class Method:
    """A named choice in one category, with the scene parameters it needs and why it exists."""
    name: str
    source: str
    needs: tuple[str, ...] = ()        # scene keys of its section it requires (viscosity: mu or alpha)
    needs_effects: tuple[str, ...] = ()  # other effects it cannot run without
    order: int = 0                     # integrators: order of accuracy in dt


def _by_name(*methods):
    return {m.name: m for m in methods}


PI = math.pi
KERNELS: dict[str, KernelMethod] = _by_name(
    KernelMethod("gaussian", (PI**-0.5, 1 / PI, PI**-1.5), False, "lecture, normalised (slip 2)"),
    KernelMethod("cubic_spline", (2 / 3, 10 / (7 * PI), 1 / PI), True, "Monaghan (1992)"),
    KernelMethod("wendland_c2", (5 / 8, 7 / (4 * PI), 21 / (16 * PI)), True, "Wendland (1995); Dehnen & Aly (2012)"),
    KernelMethod("wendland_c4", (3 / 4, 9 / (4 * PI), 495 / (256 * PI)), True, "Wendland (1995); Dehnen & Aly (2012)"),
)
FORMULATIONS: dict[str, Method] = _by_name(
    Method("lecture", "lecture step 3 as written, a = f / rho (slip 1)"),
    Method("monaghan", "Monaghan (1992): symmetric p/rho^2, momentum for any masses"),
)
VISCOSITY_MODELS: dict[str, Method] = _by_name(
    Method("laplacian", "lecture: mu lap(v) with the kernel Laplacian (slip 3)", needs=("mu",)),
    Method("morris", "Morris, Fox & Zhu (1997)", needs=("mu",)),
    Method("artificial", "Monaghan (1992), alpha term", needs=("alpha",), needs_effects=("pressure",)),
)
WALL_MODELS: dict[str, Method] = _by_name(
    Method("dummy", "fixed particles with summation density and the EOS"),
    Method("adami", "Adami, Hu & Adams (2012): extrapolated pressure, no-slip velocity"),
)
INTEGRATORS: dict[str, Method] = _by_name(
    Method("symplectic_euler", "lecture section 14.2: kick then drift", order=1),
    Method("leapfrog", "kick-drift-kick, one force evaluation per step", order=2),
    Method("explicit_euler", "drift then kick with the old velocity: for teaching, its energy drifts", order=1),
)
DENSITY_METHODS: dict[str, Method] = _by_name(
    Method("summation", "lecture step 1: rho_i = sum_j m_j W_ij, self term included"),
    Method("continuity", "Monaghan (1992): d rho_i/dt = sum_j m_j v_ij . gradW_ij, rho carried by the state",
           needs_effects=("pressure",)),
)
# Remedies beyond the lecture (docs/physics.md, remedies); each needs what ``needs_effects`` names.
DIFFUSION_MODELS: dict[str, Method] = _by_name(
    Method("molteni", "Molteni & Colagrossi (2009): delta h c0 sum_j 2 (rho_j - rho_i) x_ji . gradW_ij / r^2 V_j",
           needs=("delta",), needs_effects=("pressure",)),
    Method("fourtakas", "Fourtakas et al. (2019): Molteni's term less the hydrostatic density difference",
           needs=("delta",), needs_effects=("pressure", "gravity")),
    Method("antuono", "Antuono et al. (2010): Molteni's term less the renormalised density gradients' linear part, "
           "(rho_j - rho_i) - 1/2 (grad rho_i^L + grad rho_j^L) . x_ji", needs=("delta",), needs_effects=("pressure",)),
)
CORRECTIONS: dict[str, Method] = _by_name(
    Method("bonet_lok", "Bonet & Lok (1999): L_i gradW_ij in the pressure term, L_i = (sum_j V_j x_ji (x) gradW_ij)^-1",
           needs_effects=("pressure",)),
)
# Below this |det M_i| the correction matrix is not inverted (L_i = I): a nearly empty kernel.
CORRECTION_MIN_DET = 0.1
DAMPED_STARTS: dict[str, Method] = _by_name(
    Method("gravity_ramp", "Adami, Hu & Adams (2012): g grows as (1 + sin(pi (t/T - 1/2)))/2 over t < T",
           needs=("duration",), needs_effects=("gravity",)),
    Method("velocity", "a damping force -zeta(t) v_i, zeta = rate (1 + cos(pi t/T))/2 over t < T "
           "(dynamic relaxation of a start out of balance)", needs=("duration", "rate")),
)
SHIFTINGS: dict[str, Method] = _by_name(
    Method("sun2017", "Sun et al. (2017), delta+-SPH: after each step dr_i = -C h U dt sum_j [1 + R (W_ij/W(dx))^n] "
           "V_j gradW_ij, U = max |v| of the fluid, R = 0.2, n = 4; faded out where the kernel is not full "
           "(free surface)"),
)
SHIFT_R, SHIFT_N = 0.2, 4          # Sun et al. (2017): the anti-clustering term's weight and power
# The shift fades out with the kernel's completeness sum_j V_j W_ij (a smooth switch, no classification):
# full above SHIFT_FULL, none below SHIFT_NONE, a cubic smoothstep between (free surfaces, open corners).
SHIFT_NONE, SHIFT_FULL = 0.8, 0.95
# The effects a scene can name, in the order the engines compute them (lecture step 3's force terms,
# then the remedies that act on the density, then the one that moves the particles after the step).
EFFECTS: tuple[str, ...] = ("gravity", "pressure", "viscosity", "density_diffusion", "kernel_correction",
                            "damped_start", "particle_shifting")


def support(kernel: str, h: float, q_max: float) -> float:
    """Kernel support radius [m]: the one place that knows the Gaussian is cut at q_max h."""
    return KERNELS[kernel].support(h, q_max)
