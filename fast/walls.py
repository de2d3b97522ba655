"""Adami walls for the fast engine: each wall particle's pressure, density and no-slip velocity
from the fluid around it (Adami, Hu & Adams 2012, eqs. 22-23; docs/physics.md, Walls and periodic
axes). Dummy walls need no pass: they take summation density, the EOS and zero velocity."""

from __future__ import annotations

import math
from typing import Callable

import numba
from numba import prange

from sph.fast.eos import tait_density
from sph.fast.flags import Flags
from sph.fast.geometry import components, separation, unsigned
from sph.fast.jit import loop
from sph.fast.kernels import shape


@numba.njit(cache=True, inline="always")
def adami_walls(p_f, rho_f, v_f, x_wf, g, W_wf):
    """A fluid particle f's terms in the sums of a wall particle w (walls at rest, a_w = 0):

    p_w = [sum_f p_f W_wf + g . sum_f rho_f x_wf W_wf] / sum_f W_wf,   x_wf = x_w - x_f
    v_w = -sum_f v_f W_wf / sum_f W_wf                                  (no-slip, v_wall = 0)
    Returns (p_f W_wf + rho_f (x_wf . g) W_wf, v_f W_wf by component).
    """
    pressure = p_f * W_wf + rho_f * (x_wf[0] * g[0] + x_wf[1] * g[1] + x_wf[2] * g[2]) * W_wf
    return pressure, v_f[0] * W_wf, v_f[1] * W_wf, v_f[2] * W_wf


def compile_walls(flags: Flags) -> Callable:
    """The Adami wall pass for one set of flags."""
    KERNEL, DIM = flags.kernel, flags.dim
    PX, PY, PZ = flags.periodic
    PRESSURE, CLAMP = flags.pressure, flags.clamp

    @loop
    def walls(x, v, rho, p, is_wall, offsets, neighbours, box, g, params, v_eff):
        """Wall entries of p, rho (inverse EOS) and v_eff from the fluid neighbours; a wall particle
        with no fluid in reach gets p = 0 and v = 0. Without a pressure effect p stays 0."""
        h, norm, support2 = params.h, params.norm, params.support2
        rho0, k, gamma, background = params.rho0, params.k, params.gamma, params.background
        for i in prange(len(rho)):
            if not is_wall[i]:
                continue
            weight = 0.0
            p_sum = 0.0
            u0 = 0.0
            u1 = 0.0
            u2 = 0.0
            for t in range(offsets[i], offsets[i + 1]):
                j = neighbours[unsigned(t)]
                if is_wall[j]:
                    continue
                d0, d1, d2, r2 = separation(x, i, j, box, DIM, PX, PY, PZ)
                if r2 < support2:
                    w = shape(math.sqrt(r2) / h, KERNEL, DIM)[0] * norm
                    v_f = components(v, j, DIM)
                    p_term, s0, s1, s2 = adami_walls(p[j], rho[j], v_f, (d0, d1, d2), g, w)
                    weight += w
                    p_sum += p_term
                    u0 += s0
                    if DIM > 1:
                        u1 += s1
                    if DIM > 2:
                        u2 += s2
            if weight > 0.0:
                pw = p_sum / weight
                v_eff[i, 0] = -u0 / weight
                if DIM > 1:
                    v_eff[i, 1] = -u1 / weight
                if DIM > 2:
                    v_eff[i, 2] = -u2 / weight
            else:
                pw = 0.0
                for a in range(DIM):
                    v_eff[i, a] = 0.0
            if PRESSURE:
                if CLAMP and pw < 0.0:
                    pw = 0.0
                p[i] = pw
                rho[i] = tait_density(pw, rho0, k, gamma, background)
            else:
                p[i] = 0.0

    return walls
