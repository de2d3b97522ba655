"""What a scene selects as code (``Flags``, compile-time constants) and what it passes as numbers
(``Params``, run-time arguments) to the fast engine's passes (docs/architecture.md, the fast engine).

One compilation per distinct ``Flags`` value: every flag is a closure constant of the passes, so
Numba/LLVM remove the branches of effects the scene does not name. ``Params`` travels by value (a
tuple of floats), so changing dx or c0 does not recompile (unless it moves Fourtakas's hydrostatic
series to another length: ``hydrostatic_terms``).
"""

from __future__ import annotations

import math
from typing import NamedTuple

from sph.core import registry
from sph.core.scene import Scene
from sph.fast.integrate import RATE_AT_FORCES
from sph.fast.kernels import CODES, shape

# fastmath in the density and force loops: fused multiply-add, reciprocals, and the promise of
# finite inputs (the run driver checks finiteness outside these loops). No "reassoc": the sums keep
# the order written, so the cross-check with the reference stays near 1e-15.
FASTMATH = {"contract", "arcp", "nsz", "nnan", "ninf"}

# Fourtakas's hydrostatic density step rho^H(z) = rho0 ((1 + rho0 z / k)^(1/gamma) - 1), z = -g . x_ij, is
# taken in the pair loops as its binomial series in z (fast/eos.py: hydrostatic_density_step) to a number
# of terms fixed at compile time: neighbours are at most a support apart, so |u| = rho0 |z| / k has a bound
# (``hydrostatic_reach``). For 1 <= gamma <= 10 the term in u^(n+1) is at most u^n / (n+1) of the first,
# and the terms fall by u or faster.
SERIES_REACH = {4: 1e-4, 6: 2e-3, 8: 1e-2}  # terms -> the |u| below which their remainder is under 1e-16 of the step
SERIES_TERMS = max(SERIES_REACH)  # the longest series; beyond its reach the closed form expm1(log1p(u) / gamma)


def hydrostatic_terms(u_max: float) -> int:
    """The fewest series terms of SERIES_REACH whose remainder stays below 1e-16 of rho^H for every
    |u| <= u_max, or 0 (the closed form) beyond the longest series' reach."""
    return next((terms for terms, reach in SERIES_REACH.items() if u_max < reach), 0)


# Viscosity models as integer codes, in the registry's order; 0 = the scene names no viscosity.
NO_VISCOSITY = 0
VISCOSITY_CODES = {None: NO_VISCOSITY, **{name: code for code, name in enumerate(registry.VISCOSITY_MODELS, 1)}}
LAPLACIAN, MORRIS, ARTIFICIAL = (VISCOSITY_CODES[name] for name in ("laplacian", "morris", "artificial"))
# Density diffusion models likewise; 0 = none.
DIFFUSION_CODES = {None: 0, **{name: code for code, name in enumerate(registry.DIFFUSION_MODELS, 1)}}
MOLTENI, FOURTAKAS, ANTUONO = (DIFFUSION_CODES[name] for name in ("molteni", "fourtakas", "antuono"))


class Flags(NamedTuple):
    """Everything that selects code rather than numbers; one compilation per distinct value."""
    kernel: int
    dim: int
    periodic: tuple[bool, bool, bool]
    lecture: bool      # formulation: lecture (True) or monaghan
    pressure: bool
    gravity: bool
    viscosity: int
    adami: bool
    clamp: bool
    continuity: bool   # density by the continuity equation (else summation)
    diffusion: int     # density diffusion model code (0: none)
    damping: bool      # the damped start's velocity damping
    correction: bool   # kernel gradient correction of the pressure term
    shifting: bool     # particle shifting after each step; its sums are taken by the step's last forces pass
    walls: bool        # wall particles under a pressure: the forces pass gives their share (energy budget)
    diffusion_at_forces: bool  # the density diffusion's velocity-free part taken by the forces pass (Antuono's
                               # gradients, Molteni's or Fourtakas's whole term): the Euler schemes take the density
                               # rate at the forces' positions and densities
    hydrostatic_terms: int      # Fourtakas's hydrostatic density step: its series terms, 0 the closed form
                                # (0 for every other scene)

    @property
    def gradient_at_forces(self) -> bool:
        """The forces pass takes Antuono's renormalised gradients (its diffusion needs G_j: the continuity pass)."""
        return self.diffusion_at_forces and self.diffusion == ANTUONO

    @property
    def term_at_forces(self) -> bool:
        """The forces pass takes Molteni's or Fourtakas's whole term D_i (neither depends on the velocities)."""
        return self.diffusion_at_forces and self.diffusion != ANTUONO


class Params(NamedTuple):
    """The run-time numbers of the passes (SI units); gravity travels apart, as a (3,) array."""
    h: float
    norm: float        # sigma_d = C_d / h^d
    support2: float    # squared kernel support
    mu: float          # dynamic viscosity (laplacian, morris)
    alpha: float       # artificial viscosity
    c0: float
    rho0: float
    k: float
    gamma: float
    background: float
    delta: float       # density diffusion coefficient
    w_dx: float = 0.0  # W(dx), the particle shift's reference kernel value [1/m^d]
    zeta: float = 0.0  # the velocity damping rate at this evaluation (set per evaluation) [1/s]


def flags_for(scene: Scene) -> Flags:
    """The compile-time choices of a scene."""
    effects, pressure, viscosity = scene.effects, scene.effects.pressure, scene.effects.viscosity
    diffusion = effects.density_diffusion
    fourtakas = diffusion is not None and diffusion.model == "fourtakas"
    periodic = tuple(bool(p) for p in scene.periodic) + (False,) * (3 - scene.dim)
    return Flags(kernel=CODES[scene.discretisation.kernel], dim=scene.dim, periodic=periodic,
                 lecture=scene.discretisation.formulation == "lecture", pressure=pressure is not None,
                 gravity=effects.gravity is not None,
                 viscosity=VISCOSITY_CODES[viscosity.model if viscosity else None],
                 adami=scene.walls is not None and scene.walls.model == "adami",
                 clamp=bool(pressure and pressure.clamp_negative),
                 continuity=scene.discretisation.density == "continuity",
                 diffusion=DIFFUSION_CODES[diffusion.model if diffusion else None],
                 damping=effects.velocity_damping is not None,
                 correction=effects.kernel_correction is not None and pressure is not None,
                 shifting=effects.particle_shifting is not None,
                 walls=scene.walls is not None and pressure is not None,
                 # the integrators whose density rate is at the forces' positions; any other keeps the
                 # diffusion in the continuity pass (and Antuono's gradients in their own)
                 diffusion_at_forces=diffusion is not None and scene.time.integrator in RATE_AT_FORCES,
                 hydrostatic_terms=hydrostatic_terms(hydrostatic_reach(scene)) if fourtakas else 0)


def hydrostatic_reach(scene: Scene) -> float:
    """The largest |u| = rho0 |g . x_ij| / k of Fourtakas's hydrostatic step between neighbours: rho0 |g|
    support / k (the gravity ramp only lowers g)."""
    g = math.hypot(*scene.effects.gravity.g) if scene.effects.gravity else 0.0
    return scene.fluid.rho0 * g * scene.discretisation.support / scene.k


def params_for(scene: Scene) -> Params:
    """The run-time numbers of a scene; the kernel's normalisation and support are the registry's."""
    disc, pressure, viscosity = scene.discretisation, scene.effects.pressure, scene.effects.viscosity
    norm = float(registry.KERNELS[disc.kernel].norm(scene.dim, disc.h))
    return Params(h=float(disc.h), norm=norm,
                  support2=float(disc.support**2),
                  mu=float(viscosity.mu or 0.0) if viscosity else 0.0,
                  alpha=float(viscosity.alpha or 0.0) if viscosity else 0.0,
                  c0=float(scene.c0), rho0=float(scene.fluid.rho0), k=float(scene.k),
                  gamma=float(pressure.gamma) if pressure else 7.0,
                  background=float(pressure.background) if pressure else 0.0,
                  delta=float(scene.effects.density_diffusion.delta) if scene.effects.density_diffusion else 0.0,
                  w_dx=float(shape(disc.dx / disc.h, CODES[disc.kernel], scene.dim)[0]) * norm)
