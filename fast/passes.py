"""The fast engine's passes for one set of flags, composed once per ``Flags`` value: density
(lecture step 1), EOS (step 2), Adami walls, per-particle volumes, the continuity equation (with
continuity density), Antuono's density gradients (unless the forces pass takes them), forces
(step 3, with the kernel correction's matrices and, for the Euler schemes, the density diffusion's
velocity-free part), the particle shift's sums of a given state (a step's come from its forces pass)
and the step-6 interpolation, as loops parallel over particles with no atomics: gather loops, but
for the density and continuity passes, which take each pair once (fast/density.py) unless an axis
is periodic.

Every flag is a closure constant of the loops, so Numba/LLVM remove the branches of effects the
scene does not name: a scene without viscosity runs a loop with no viscosity code in it. The
numbers travel as ``Params`` (run-time arguments), so changing dx or c0 does not recompile.
"""

from __future__ import annotations

from functools import lru_cache
from typing import Callable, NamedTuple

from sph.fast.continuity import compile_continuity
from sph.fast.correction import compile_density_gradient
from sph.fast.density import compile_density
from sph.fast.eos import compile_pressure
from sph.fast.flags import Flags
from sph.fast.forces import compile_forces, compile_per_particle
from sph.fast.interpolate import compile_interpolate
from sph.fast.shifting import compile_shift_sums, displacement, max_fluid_speed
from sph.fast.walls import compile_walls


class Passes(NamedTuple):
    """The compiled loops (compiled on first call, cached on disk), with their arguments."""
    density: Callable       # (x, m, offsets, upper, neighbours, chunks, box, params, rho)
    pressure: Callable      # (rho, params, p)
    walls: Callable         # Adami: (x, v, rho, p, is_wall, offsets, neighbours, box, g, params, v_eff)
    per_particle: Callable  # V and the forces pass's packed rows: (x, v, m, rho, p, is_wall, V, P)
    continuity: Callable    # (x, v, m, rho, V, is_wall, offsets, upper, neighbours, chunks, box, g, params, rows,
                            #  drho, D)
    density_gradient: Callable  # Antuono's rows: (x, V, rho, is_wall, offsets, neighbours, box, params, rows)
    forces: Callable        # (P, offsets, neighbours, box, g, params, a, shift_sums, rows, D) -> the energy
                            #  budget's power sums
    interpolate: Callable   # (points, x, V, values, cell_lower, edge, count, start, periodic, box, params, out, shepard)
    shift_sums: Callable    # (x, m, is_wall, offsets, neighbours, box, params, sums)
    displacement: Callable  # the shift from its sums: (sums, is_wall, scale, dr)
    max_fluid_speed: Callable  # the shift's U: (v, is_wall) -> max |v| over the fluid


@lru_cache(maxsize=None)
def compile_passes(flags: Flags) -> Passes:
    """The specialised loops for one set of flags."""
    return Passes(density=compile_density(flags), pressure=compile_pressure(flags), walls=compile_walls(flags),
                  per_particle=compile_per_particle(flags), continuity=compile_continuity(flags),
                  density_gradient=compile_density_gradient(flags),
                  forces=compile_forces(flags),
                  interpolate=compile_interpolate(flags), shift_sums=compile_shift_sums(flags),
                  displacement=displacement, max_fluid_speed=max_fluid_speed)
