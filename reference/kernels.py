"""Smoothing kernels of the reference engine (lecture ch. 14, "kernel function W").

Every kernel is radial, W(x) = W(r) with r = |x|, and is written as a
dimensionless shape function of q = r/h:

    W(r)     = C_d / h^d     * w(q)
    W'(r)    = C_d / h^(d+1) * w'(q)
    W'(r)/r  = C_d / h^(d+2) * (w'(q)/q)
    W''(r)   = C_d / h^(d+2) * w''(q)

so that sigma_d = C_d / h^d is the usual normalisation constant
(docs/physics.md, Kernels).  Each shape function returns
w, w'/q and w'' in closed form; w'/q is written without dividing by q, so
gradW = (W'/r) dx is finite at r = 0.

Two of the lecture's slips are corrected here (docs/physics.md, the lecture's slips):

* slip 2: the lecture's Gaussian exp(-r^2/sigma^2) is not normalised; we use
  W = exp(-q^2) / (pi^(d/2) h^d), truncated at q_max (default 3).
* slip 3: the Laplacian of a radial function in d dimensions is
  W'' + (d-1) W'/r.  The lecture's derivation takes the trace of the identity
  as 1 instead of d and keeps only W''; the two agree in 1-D only.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.special import gammaincc

from sph.core import registry

# The kernel names, constants C_d and support rule are the registry's (sph.core.registry.KERNELS);
# this file adds the shape functions w, w'/q and w'' of each.
KERNELS: tuple[str, ...] = tuple(registry.KERNELS)

# A shape function maps (q, dim) to (w(q), w'(q)/q, w''(q)); values beyond the
# support are masked to zero by the caller.
_Shapes = tuple[np.ndarray, np.ndarray, np.ndarray]


def _gaussian(q: np.ndarray, dim: int) -> _Shapes:
    # Lecture's Gaussian, normalised (slip 2): w = exp(-q^2),
    # w' = -2 q e  ->  w'/q = -2 e,  w'' = (4 q^2 - 2) e.
    e = np.exp(-q * q)
    return e, -2.0 * e, (4.0 * q * q - 2.0) * e


def _cubic_spline(q: np.ndarray, dim: int) -> _Shapes:
    # Monaghan (1992), M4 B-spline, support 2h:
    #   q < 1:      w = 1 - 1.5 q^2 + 0.75 q^3, w'/q = -3 + 2.25 q,       w'' = -3 + 4.5 q
    #   1 <= q < 2: w = 0.25 (2 - q)^3,          w'/q = -0.75 (2 - q)^2/q, w'' = 1.5 (2 - q)
    # The outer branch divides by q only where q >= 1 (qo is clipped to 1 so the
    # unused branch of np.where never divides by zero).
    inner = q < 1.0
    qo = np.maximum(q, 1.0)
    t = 2.0 - qo
    w = np.where(inner, 1.0 - 1.5 * q**2 + 0.75 * q**3, 0.25 * t**3)
    w_q = np.where(inner, -3.0 + 2.25 * q, -0.75 * t**2 / qo)
    w2 = np.where(inner, -3.0 + 4.5 * q, 1.5 * t)
    return w, w_q, w2


def _wendland_c2(q: np.ndarray, dim: int) -> _Shapes:
    # Wendland (1995); Dehnen & Aly (2012), Table 1; s = 1 - q/2, support 2h.
    s = 1.0 - 0.5 * q
    if dim == 1:
        # psi_{1,1}: w = s^3 (1.5 q + 1), w' = -3 q s^2, w'' = s (4.5 q - 3)
        return s**3 * (1.5 * q + 1.0), -3.0 * s**2, s * (4.5 * q - 3.0)
    # psi_{3,1} (d = 2, 3): w = s^4 (2 q + 1), w' = -5 q s^3, w'' = s^2 (10 q - 5)
    return s**4 * (2.0 * q + 1.0), -5.0 * s**3, s**2 * (10.0 * q - 5.0)


def _wendland_c4(q: np.ndarray, dim: int) -> _Shapes:
    # Wendland (1995); Dehnen & Aly (2012), Table 1; s = 1 - q/2, support 2h.
    s = 1.0 - 0.5 * q
    if dim == 1:
        # psi_{2,2}: w = s^5 (2 q^2 + 2.5 q + 1),
        #   w'/q = -3.5 s^4 (1 + 2 q),  w'' = -3.5 s^3 (1 + 1.5 q - 6 q^2)
        return (
            s**5 * (2.0 * q**2 + 2.5 * q + 1.0),
            -3.5 * s**4 * (1.0 + 2.0 * q),
            -3.5 * s**3 * (1.0 + 1.5 * q - 6.0 * q**2),
        )
    # psi_{4,2} (d = 2, 3): w = s^6 (35/12 q^2 + 3 q + 1),
    #   w'/q = -(14/3) s^5 (1 + 2.5 q),  w'' = -(14/3) s^4 (1 + 2 q - 8.75 q^2)
    return (
        s**6 * (35.0 / 12.0 * q**2 + 3.0 * q + 1.0),
        -14.0 / 3.0 * s**5 * (1.0 + 2.5 * q),
        -14.0 / 3.0 * s**4 * (1.0 + 2.0 * q - 8.75 * q**2),
    )


# the shape function of each kernel of sph.core.registry.KERNELS, named after it (_gaussian for "gaussian")
_SHAPES: dict[str, Callable[[np.ndarray, int], _Shapes]] = {name: globals()[f"_{name}"] for name in KERNELS
                                                            if f"_{name}" in globals()}


@dataclass(frozen=True)
class Kernel:
    """A radial SPH kernel W(r) of smoothing length h in `dim` dimensions.

    `q_max` is the Gaussian's truncation radius in units of h; the compact
    kernels (cubic spline, Wendland) always vanish for q >= 2 and ignore it.
    All methods take r >= 0 (array or scalar) and return 0 beyond `support`.
    """

    name: str
    dim: int
    h: float
    q_max: float = 3.0

    def __post_init__(self) -> None:
        if self.name not in _SHAPES:
            raise ValueError(f"unknown kernel {self.name!r}; allowed: {', '.join(_SHAPES)}")
        integral_dim = isinstance(self.dim, (int, np.integer)) and not isinstance(self.dim, bool)
        if not integral_dim or self.dim not in (1, 2, 3):
            raise ValueError(f"kernel dim must be 1, 2 or 3, got {self.dim!r}")
        if not (np.isfinite(self.h) and self.h > 0):
            raise ValueError(f"smoothing length h must be finite and > 0, got {self.h!r}")
        if not (np.isfinite(self.q_max) and self.q_max > 0):
            raise ValueError(f"q_max must be finite and > 0, got {self.q_max!r}")

    @property
    def _q_support(self) -> float:
        """Support radius in units of h, by the registry's rule: q_max for the Gaussian, 2 otherwise."""
        return registry.KERNELS[self.name].support_q(self.q_max)

    @property
    def support(self) -> float:
        """Radius beyond which W == 0: q_max*h for the Gaussian, 2h otherwise."""
        return self._q_support * self.h

    def _shapes(self, r: np.ndarray | float) -> tuple[_Shapes, float]:
        """(w, w'/q, w'') at q = r/h, zero for q >= q_support, and C_d (the registry's constant)."""
        shape = _SHAPES[self.name]
        r = np.asarray(r, dtype=float)
        q = r / self.h
        # Zero where either r >= support or q >= q_support (the two can differ by one rounding).
        inside = (r < self.support) & (q < self._q_support)
        qc = np.minimum(q, self._q_support)  # no overflow in the discarded values far outside
        w, w_q, w2 = (np.where(inside, f, 0.0) for f in shape(qc, self.dim))
        return (w, w_q, w2), registry.KERNELS[self.name].normalisation[self.dim - 1]

    def W(self, r: np.ndarray | float) -> np.ndarray:
        """Kernel value W(r) = C_d/h^d w(q)."""
        (w, _, _), c = self._shapes(r)
        return c / self.h**self.dim * w

    def dWdr(self, r: np.ndarray | float) -> np.ndarray:
        """Radial derivative W'(r) = C_d/h^(d+1) q (w'/q)."""
        (_, w_q, _), c = self._shapes(r)
        q = np.minimum(np.asarray(r, dtype=float) / self.h, self._q_support)
        return c / self.h ** (self.dim + 1) * q * w_q

    def d2Wdr2(self, r: np.ndarray | float) -> np.ndarray:
        """Second radial derivative W''(r) = C_d/h^(d+2) w''(q)."""
        (_, _, w2), c = self._shapes(r)
        return c / self.h ** (self.dim + 2) * w2

    def dW_over_r(self, r: np.ndarray | float) -> np.ndarray:
        """W'(r)/r = C_d/h^(d+2) (w'/q), in closed form: finite at r = 0."""
        (_, w_q, _), c = self._shapes(r)
        return c / self.h ** (self.dim + 2) * w_q

    def lapW(self, r: np.ndarray | float) -> np.ndarray:
        """Laplacian of W(|x|) in `dim` dimensions: W'' + (d-1) W'/r (slip 3).

        The lecture keeps only W''; that is the Laplacian in 1-D only.
        """
        (_, w_q, w2), c = self._shapes(r)
        return c / self.h ** (self.dim + 2) * (w2 + (self.dim - 1) * w_q)

    def gradW(self, dx: np.ndarray, r: np.ndarray) -> np.ndarray:
        """Gradient with respect to x_i of W(|x_i - x_j|): (W'(r)/r) dx.

        dx = x_i - x_j, shape (n, dim); r = |dx|, shape (n,).  Returns shape
        (n, dim); antisymmetric in dx, zero at dx = 0.
        """
        dx = np.asarray(dx, dtype=float)
        if dx.shape[-1:] != (self.dim,):
            raise ValueError(f"dx must have last axis of length {self.dim}, got shape {dx.shape}")
        return self.dW_over_r(r)[..., None] * dx

    def mass(self) -> float:
        """Integral of W over R^d, analytic.

        1 for the compact kernels.  The Gaussian is *not* renormalised on its
        truncated support: inside it W is the normalised Gaussian of slip 2
        whatever q_max is, and the truncation error stays visible (it is part
        of the cost study, docs/physics.md, the lecture's slips) instead of being hidden in a
        q_max-dependent constant.  Its mass is P(d/2, q_max^2) =
        1 - Q(d/2, q_max^2), Q the regularised upper incomplete gamma
        function; the loss Q(d/2, 9) at q_max = 3 is 2.2e-5 (1-D),
        1.2e-4 (2-D), 4.4e-4 (3-D).
        """
        if self.name != "gaussian":
            return 1.0
        return float(1.0 - gammaincc(0.5 * self.dim, self.q_max**2))


def make_kernel(name: str, dim: int, h: float, q_max: float = 3.0) -> Kernel:
    """Build a kernel, validating name (one of KERNELS), dim in 1..3, h > 0, q_max > 0.

    Raises ValueError with the allowed values on bad input.
    """
    return Kernel(name=name, dim=dim, h=float(h), q_max=float(q_max))
