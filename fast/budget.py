"""The energy budget's sums for the fast engine: one parallel pass over the particles, no copies
(sph/core/budget.py says what the book does with them)."""

from __future__ import annotations

from numba import prange

from sph.fast.jit import loop


@loop
def power_sums(m, is_wall, a_k, v, a):
    """(sum_i m_i a_k,i . v_i, sum_i m_i a_k,i . a_i) over the fluid particles: a term's power at the
    current velocity and its rate of change under a kick."""
    power = 0.0
    drift = 0.0
    for i in prange(len(m)):
        p_i = 0.0  # per particle first: Numba recognises a reduction only at the prange level
        q_i = 0.0
        for c in range(v.shape[1]):
            p_i += a_k[i, c] * v[i, c]
            q_i += a_k[i, c] * a[i, c]
        weight = 0.0 if is_wall[i] else m[i]
        power += weight * p_i
        drift += weight * q_i
    return power, drift


@loop
def fluid_work(m, is_wall, dr, g):
    """sum_i m_i dr_i . g over the fluid particles (g: 3 entries, the first d used): gravity's work along
    a displacement (the particle shift's) or its power along v and a (the gravity a ramp holds back); the
    same sum as sph/core/budget.py's fluid_dot, without its masked copies."""
    total = 0.0
    for i in prange(len(m)):
        s = 0.0
        for c in range(dr.shape[1]):
            s += dr[i, c] * g[c]
        weight = 0.0 if is_wall[i] else m[i]
        total += weight * s
    return total
