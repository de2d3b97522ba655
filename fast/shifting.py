"""Particle shifting for the fast engine (Sun et al. 2017, delta+-SPH; reference/shifting.py has the
formula and docs/physics.md, remedies, the why). The shift of a step is built from two sums per
particle, the weighted concentration gradient and the kernel completeness, taken at the positions of
the step's last force evaluation (x^(n+1) for leapfrog's a^(n+1), x^n for the Euler schemes) by the
forces pass itself through ``shift_pair``; ``compile_shift_sums`` takes them on their own, for the
shift of a given state (``FastEngine.shift``: the engines' cross-check). ``displacement`` turns the
sums into dr. Compiled only for scenes with [effects.particle_shifting]."""

from __future__ import annotations

import math
from typing import Callable

import numba
from numba import prange

from sph.core.registry import SHIFT_FULL, SHIFT_N, SHIFT_NONE, SHIFT_R
from sph.fast.flags import FASTMATH, Flags
from sph.fast.geometry import separation, unsigned
from sph.fast.jit import loop
from sph.fast.kernels import shape

SUMS = 4  # columns of the sums: the weighted gradient (3 components), the completeness


@numba.njit(cache=True, inline="always")
def fade(fill):
    """phi = smoothstep of the kernel completeness: 0 below SHIFT_NONE, 1 above SHIFT_FULL."""
    s = min(max((fill - SHIFT_NONE) / (SHIFT_FULL - SHIFT_NONE), 0.0), 1.0)
    return s * s * (3.0 - 2.0 * s)


@numba.njit(cache=True, inline="always")
def shift_pair(W_ij, dW_r, W_dx, V_j):
    """One pair's shares of the sums: c_ij, with [1 + R (W_ij / W(dx))^n] V_j gradW_ij = c_ij x_ij
    (Sun et al. 2017), and V_j W_ij of the completeness; V_j = m_j / rho0, dW_r = W'(r)/r."""
    return (1.0 + SHIFT_R * (W_ij / W_dx) ** SHIFT_N) * V_j * dW_r, V_j * W_ij


@loop
def max_fluid_speed(v, is_wall):
    """U = max |v_i| over the fluid (0 without fluid), the shift's velocity scale, as
    State.max_fluid_speed gives it, in one compiled pass: NumPy's einsum and masked maximum cost
    0.36 ms at N = 1e5, a sixth of the shift's price over the plain step."""
    top = 0.0
    nans = 0
    for i in prange(len(v)):
        s = 0.0
        for k in range(v.shape[1]):
            s += v[i, k] * v[i, k]
        fluid = not is_wall[i]
        nans += fluid and s != s  # Numba's max drops a NaN, where State.max_fluid_speed returns it
        top = max(top, s if fluid and s == s else 0.0)  # prange reductions
    return math.nan if nans else math.sqrt(top)


@loop
def displacement(sums, is_wall, scale, dr):
    """dr_i = -scale phi(fill_i) sum_j [1 + R (W_ij/W(dx))^n] V_j gradW_ij for fluid particles (scale =
    C h U dt), 0 for walls; ``sums`` holds the gradient's components and the completeness fill_i."""
    n, dim = dr.shape
    for i in prange(n):
        s = 0.0 if is_wall[i] else -scale * fade(sums[i, 3])
        for a in range(dim):
            dr[i, a] = s * sums[i, a]


def compile_shift_sums(flags: Flags) -> Callable:
    """The pass that takes the shift's sums on its own, for one set of flags."""
    KERNEL, DIM = flags.kernel, flags.dim
    PX, PY, PZ = flags.periodic

    @loop(fastmath=FASTMATH)
    def shift_sums(x, m, is_wall, offsets, neighbours, box, params, sums):
        """sums_i = (sum_j c_ij x_ij, m_i/rho0 W(0) + sum_j V_j W_ij) for every fluid particle, 0 for
        walls (``shift_pair``)."""
        h, norm, support2, w_dx = params.h, params.norm, params.support2, params.w_dx
        grad_norm = norm / (h * h)
        inv_rho0 = 1.0 / params.rho0
        w_self = shape(0.0, KERNEL, DIM)[0] * norm
        for i in prange(len(m)):
            g0 = 0.0
            g1 = 0.0
            g2 = 0.0
            fill = 0.0
            if not is_wall[i]:
                fill = m[i] * inv_rho0 * w_self
                for t in range(offsets[i], offsets[i + 1]):
                    j = neighbours[unsigned(t)]
                    d0, d1, d2, r2 = separation(x, i, j, box, DIM, PX, PY, PZ)
                    if r2 >= support2:
                        continue
                    w, dw_q, _ = shape(math.sqrt(r2) / h, KERNEL, DIM)
                    c, f = shift_pair(w * norm, dw_q * grad_norm, w_dx, m[j] * inv_rho0)
                    g0 += c * d0
                    g1 += c * d1
                    g2 += c * d2
                    fill += f
            sums[i, 0] = g0
            sums[i, 1] = g1
            sums[i, 2] = g2
            sums[i, 3] = fill

    return shift_sums
