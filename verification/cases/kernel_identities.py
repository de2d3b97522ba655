"""Kernel identities per kernel and dimension: normalisation, derivatives, Laplacian, lattice sums,
for the kernels of both engines.

The reference engine's kernels are ``sph.reference.kernels`` (NumPy); the fast engine's are the Numba
function ``sph.fast.kernels.shape`` of q = r/h, scaled here by the registry's C_d / h^d. The two are
written independently, so each is held against the same identities with the same bounds.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np
from scipy import integrate

from sph.core.registry import KERNELS, support
from sph.fast.kernels import CODES, shape
from sph.reference.kernels import make_kernel
from sph.verification.case import Check, Context, Outcome, markdown_table

NAME = "kernel_identities"
TITLE = "Kernel identities (normalisation, Laplacian, lattice sums), every kernel in 1-3 D, both engines"
WHAT = ("For each kernel and dimension, on the reference engine's kernels (reference/kernels.py) and on the "
        "fast engine's (the Numba shape functions of fast/kernels.py with the registry's normalisation; "
        "checks named ..._fast): the integral of W over R^d equals its analytic mass (1 for the "
        "compact kernels, 1 - Q(d/2, q_max^2) for the truncated Gaussian) to 1e-8 by radial quadrature; "
        "the Laplacian lapW = W'' + (d-1) W'/r matches a finite-difference Laplacian of W(|x|) (lecture "
        "slip 3: W'' alone does not, except in 1-D); on a regular lattice at h/dx = 1.3 and 2.0 the "
        "partition of unity S0 = sum_j V W_ij and the first moment S1 = sum_j V (x_j - x_i) gradW_ij "
        "approach 1, within 0.02 (1.5 dx/h)^(d+3) (the bound of tests/test_kernels.py, from the kernels' "
        "Fourier decay; docs/physics.md quotes S0 = 1.0105 for Wendland C2 in 2-D at h/dx = 1.3).")


# Not cached on disk: Numba's cache key is this file alone, and a cached loop would keep an old
# copy of ``shape`` (inlined) after fast/kernels.py changed; compiling takes about a second.
@numba.njit
def _fast_shapes(q: np.ndarray, code: int, dim: int, q_support: float):
    """(w, w'/q, w'') of the fast engine's ``shape`` at every q, zero from q_support on."""
    w, w_q, w2 = np.zeros_like(q), np.zeros_like(q), np.zeros_like(q)
    for k in range(q.size):
        if q[k] < q_support:
            w[k], w_q[k], w2[k] = shape(q[k], code, dim)
    return w, w_q, w2


@dataclass(frozen=True)
class FastKernel:
    """The fast engine's kernel with the methods of the reference ``Kernel`` that the identities use,
    so that the same checks run on both: W = C_d / h^d w(q), W'/r = C_d / h^(d+2) (w'/q),
    W'' = C_d / h^(d+2) w'' (docs/physics.md, Kernels), C_d from the registry."""
    name: str
    dim: int
    h: float
    q_max: float = 3.0

    @property
    def support(self) -> float:
        return support(self.name, self.h, self.q_max)

    def _shapes(self, r) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
        """(w, w'/q, w'') at q = r/h, shaped like r, and C_d."""
        q = np.asarray(r, dtype=float) / self.h
        shapes = _fast_shapes(np.ascontiguousarray(q.ravel()), CODES[self.name], self.dim,
                              KERNELS[self.name].support_q(self.q_max))
        return (*(a.reshape(q.shape) for a in shapes), KERNELS[self.name].normalisation[self.dim - 1])

    def W(self, r) -> np.ndarray:
        w, _, _, c = self._shapes(r)
        return c / self.h**self.dim * w

    def d2Wdr2(self, r) -> np.ndarray:
        _, _, w2, c = self._shapes(r)
        return c / self.h ** (self.dim + 2) * w2

    def lapW(self, r) -> np.ndarray:
        """W'' + (d-1) W'/r."""
        _, w_q, w2, c = self._shapes(r)
        return c / self.h ** (self.dim + 2) * (w2 + (self.dim - 1) * w_q)

    def gradW(self, dx: np.ndarray, r: np.ndarray) -> np.ndarray:
        """(W'(r)/r) dx with dx = x_i - x_j."""
        _, w_q, _, c = self._shapes(r)
        return (c / self.h ** (self.dim + 2) * w_q)[..., None] * np.asarray(dx, dtype=float)


KERNEL_OF = {"reference": make_kernel, "fast": FastKernel}  # engine -> kernel(name, dim, h)


def radial_mass(kernel) -> float:
    """integral of W over R^d by radial quadrature, split at q = 1 for the piecewise spline."""
    d, h = kernel.dim, kernel.h
    shell = {1: lambda r: 2.0, 2: lambda r: 2 * np.pi * r, 3: lambda r: 4 * np.pi * r * r}[d]
    f = lambda r: shell(r) * float(kernel.W(np.array([r]))[0])  # noqa: E731
    return sum(integrate.quad(f, a, b, epsabs=1e-13, epsrel=1e-12, limit=200)[0]
               for a, b in ((0, h), (h, kernel.support)))


def laplacian_error(kernel, use_trace: bool = True) -> float:
    """max relative difference of lapW (or W'' alone) from a central-difference Laplacian of W(|x|)."""
    rng = np.random.default_rng(1)
    d, h = kernel.dim, kernel.h
    eps = 2e-4 * h
    worst = 0.0
    for _ in range(20):
        direction = rng.normal(size=d)
        x = direction / np.linalg.norm(direction) * rng.uniform(0.3, 1.2) * h
        fd = 0.0
        for a in range(d):
            e = np.zeros(d)
            e[a] = eps
            w = [float(kernel.W(np.array([np.linalg.norm(x + s * e)]))[0]) for s in (-1, 0, 1)]
            fd += (w[0] - 2 * w[1] + w[2]) / eps**2
        r = np.array([np.linalg.norm(x)])
        value = float(kernel.lapW(r)[0] if use_trace else kernel.d2Wdr2(r)[0])
        worst = max(worst, abs(value - fd) / (abs(fd) + 1e-3 * abs(float(kernel.W(np.zeros(1))[0])) / h**2))
    return worst


def lattice_sums(kernel, dx: float) -> tuple[float, float]:
    """|S0 - 1| and max |S1 - I| at a lattice point."""
    d = kernel.dim
    reach = int(np.ceil(kernel.support / dx)) + 1
    axes = np.meshgrid(*([np.arange(-reach, reach + 1) * dx] * d), indexing="ij")
    xj = np.stack([a.ravel() for a in axes], axis=1)
    r = np.linalg.norm(xj, axis=1)
    V = dx**d
    s0 = V * kernel.W(r).sum()
    grad = kernel.gradW(-xj, r)  # gradW_ij with x_i = 0: dx = x_i - x_j = -x_j
    s1 = V * np.einsum("pa,pb->ab", xj, grad)
    return abs(s0 - 1), float(np.max(np.abs(s1 - np.eye(d))))


def run(ctx: Context) -> Outcome:
    checks, rows = [], []
    for engine, make in KERNEL_OF.items():
        suffix = "" if engine == "reference" else f"_{engine}"  # the reference keeps its baseline names
        for name in KERNELS:
            for d in (1, 2, 3):
                kernel = make(name, d, 1.0)
                mass = make_kernel(name, d, 1.0).mass()  # analytic (the Gaussian's truncated mass)
                mass_err = abs(radial_mass(kernel) - mass)
                lap_err = laplacian_error(kernel)
                w2_err = laplacian_error(kernel, use_trace=False)
                checks.append(Check(f"{name}_{d}d_normalisation{suffix}", mass_err, 1e-8))
                checks.append(Check(f"{name}_{d}d_laplacian{suffix}", lap_err, 1e-4, note="lapW vs finite differences"))
                if d > 1:  # slip 3: W'' alone is not the Laplacian
                    checks.append(Check(f"{name}_{d}d_d2W_alone_is_not_laplacian{suffix}", w2_err, 0.1, sense=">=",
                                        note="W'' alone misses (d-1) W'/r"))
                row = [engine, name, d, mass, mass_err, lap_err, w2_err]
                for h_over_dx in (1.3, 2.0):
                    e0, e1 = lattice_sums(make(name, d, h_over_dx), 1.0)
                    bound = 0.02 * (1.5 / h_over_dx) ** (d + 3) if name != "gaussian" else 0.02
                    tag = f"h{h_over_dx:g}".replace(".", "p")  # h1p3: the metric is a baseline key
                    checks.append(Check(f"{name}_{d}d_S0_{tag}{suffix}", e0, bound))
                    checks.append(Check(f"{name}_{d}d_S1_{tag}{suffix}", e1, bound))
                    row += [e0, e1]
                rows.append(row)
    table = markdown_table(["engine", "kernel", "d", "mass", "|mass err|", "lapW err", "W'' err",
                            "|S0-1| 1.3", "|S1-I| 1.3", "|S0-1| 2.0", "|S1-I| 2.0"], rows)
    return Outcome(checks=checks, table=table)
