"""Smoothing kernels for the fast engine, as Numba functions of q = r/h (written independently).

``shape(q, KERNEL, DIM)`` returns (w, w'/q, w'') of the dimensionless shape; the engine multiplies
by the normalisation C_d / h^d (and 1/h^2 for the derivatives), which it takes from
``sph.core.registry`` with the support. KERNEL and DIM are compile-time constants in the engine's
specialised loops, so only one branch survives compilation.
Sources: Monaghan (1992) cubic spline; Wendland (1995), Dehnen & Aly (2012) Wendland C2/C4;
the lecture's Gaussian exp(-q^2), normalised by pi^(-d/2) and truncated at q_max (not renormalised).
"""

from __future__ import annotations

import math

import numba

from sph.core import registry

# The kernels as integer codes, in the registry's order (0 = gaussian, ..., 3 = wendland_c4).
CODES = {name: code for code, name in enumerate(registry.KERNELS)}
GAUSSIAN, CUBIC_SPLINE, WENDLAND_C2, WENDLAND_C4 = (CODES[name] for name in
                                                    ("gaussian", "cubic_spline", "wendland_c2", "wendland_c4"))


@numba.njit(cache=True, inline="always")
def shape(q: float, kernel: int, dim: int):
    """(w, w'/q, w'') at q inside the support; the caller checks q < support."""
    if kernel == GAUSSIAN:
        e = math.exp(-q * q)
        return e, -2.0 * e, (4.0 * q * q - 2.0) * e
    if kernel == CUBIC_SPLINE:
        if q < 1.0:
            return 1.0 - 1.5 * q * q + 0.75 * q * q * q, -3.0 + 2.25 * q, -3.0 + 4.5 * q
        t = 2.0 - q
        return 0.25 * t * t * t, -0.75 * t * t / q, 1.5 * t
    s = 1.0 - 0.5 * q
    if kernel == WENDLAND_C2:
        if dim == 1:
            return s * s * s * (1.5 * q + 1.0), -3.0 * s * s, s * (4.5 * q - 3.0)
        s2 = s * s
        return s2 * s2 * (2.0 * q + 1.0), -5.0 * s2 * s, s2 * (10.0 * q - 5.0)
    # WENDLAND_C4
    if dim == 1:
        s3 = s * s * s
        return (s3 * s * s * (2.0 * q * q + 2.5 * q + 1.0), -3.5 * s3 * s * (1.0 + 2.0 * q),
                -3.5 * s3 * (1.0 + 1.5 * q - 6.0 * q * q))
    s2 = s * s
    s4 = s2 * s2
    return (s4 * s2 * (35.0 / 12.0 * q * q + 3.0 * q + 1.0), -14.0 / 3.0 * s4 * s * (1.0 + 2.5 * q),
            -14.0 / 3.0 * s4 * (1.0 + 2.0 * q - 8.75 * q * q))
