"""Tests of reference/kernels.py against theory (docs/physics.md: Kernels, The lecture's slips).

Every assertion compares with a closed form, an identity of theory, or a
truncation-error bound stated next to it; none takes the module's own output
as its reference value.

Bounds on the dimensionless shape functions used below (max over each smooth
piece of the support, computed symbolically for every kernel and dimension):
    |w| <= 1,  |w'''| <= 15 (Wendland C2, d >= 2),  |w''''| <= 105 (Wendland C4, d >= 2),
    |d^4/dx^4 w(|x|)| <= 91 for |x| >= 0.2 (2-D and 3-D; 1-D: |w''''| <= 53); we use 100.
The physical derivatives are W^(n) = (C_d / h^(d+n)) w^(n), with C_d = W(0) h^d
since w(0) = 1 for every kernel.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.integrate import quad
from scipy.special import erfc

from sph.reference.kernels import KERNELS, Kernel, make_kernel

DIMS = (1, 2, 3)
H = 0.37  # a smoothing length != 1, so that every power of h is exercised
COMPACT = tuple(k for k in KERNELS if k != "gaussian")
ALL = [(name, d) for name in KERNELS for d in DIMS]

EPS = np.finfo(float).eps
SURFACE = {1: 2.0, 2: 2.0 * np.pi, 3: 4.0 * np.pi}  # "area" of the unit sphere in R^d


def kernel(name: str, d: int, h: float = H, q_max: float = 3.0) -> Kernel:
    return make_kernel(name, d, h, q_max)


def scale(k: Kernel, n: int) -> float:
    """C_d / h^(d+n): the natural size of the n-th radial derivative."""
    return float(k.W(0.0)) / k.h**n


def radial_integral(k: Kernel, f, power: int) -> float:
    """S_d * int_0^support r^power f(r) dr, split where the kernel has a kink."""
    points = [k.h] if k.name == "cubic_spline" else None
    val, _ = quad(lambda r: r**power * float(f(r)), 0.0, k.support, points=points,
                  epsabs=1e-11, epsrel=1e-12, limit=200)
    return SURFACE[k.dim] * val


def smooth_q(k: Kernel, n: int = 200) -> np.ndarray:
    """Radii q = r/h inside the support, away from the origin, the edge and the cubic spline's q = 1."""
    q = np.linspace(0.05, k.support / k.h - 0.05, n)
    return q[np.abs(q - 1.0) > 0.02] if k.name == "cubic_spline" else q


# --- 1. normalisation -------------------------------------------------------------------

@pytest.mark.parametrize("name", COMPACT)
@pytest.mark.parametrize("d", DIMS)
def test_compact_kernels_integrate_to_one(name, d):
    k = kernel(name, d)
    assert radial_integral(k, k.W, d - 1) == pytest.approx(1.0, abs=1e-8)
    assert k.mass() == 1.0


# Fraction of the Gaussian's mass beyond q = 3, Q(d/2, 9), in closed form
# (erfc and exp, independent of scipy's gammaincc) and as quoted in docs/physics.md.
GAUSS_LOSS = {
    1: (erfc(3.0), "2.2e-05"),
    2: (math.exp(-9.0), "1.2e-04"),
    3: (erfc(3.0) + 6.0 / math.sqrt(math.pi) * math.exp(-9.0), "4.4e-04"),
}


@pytest.mark.parametrize("d", DIMS)
def test_truncated_gaussian_mass_and_loss(d):
    k = kernel("gaussian", d)
    assert radial_integral(k, k.W, d - 1) == pytest.approx(k.mass(), abs=1e-8)
    exact_loss, quoted = GAUSS_LOSS[d]
    assert 1.0 - k.mass() == pytest.approx(exact_loss, rel=1e-10)
    assert f"{1.0 - k.mass():.1e}" == quoted  # two significant digits


@pytest.mark.parametrize("q_max", [1.5, 2.5, 4.0])
@pytest.mark.parametrize("d", DIMS)
def test_gaussian_mass_follows_q_max(d, q_max):
    k = kernel("gaussian", d, q_max=q_max)
    assert k.support == pytest.approx(q_max * H)
    assert radial_integral(k, k.W, d - 1) == pytest.approx(k.mass(), abs=1e-8)


# --- 2. radial derivatives against central differences ------------------------------------

@pytest.mark.parametrize("name,d", ALL)
def test_radial_derivatives_match_central_differences(name, d):
    # Central difference with step e = eta*h:
    #   |FD - f'| <= e^2/6 max|f'''| + rounding ~ 10 eps max|f| / e.
    # In units of C_d/h^(d+n): W' needs |w'''| <= 15, W'' needs |w''''| <= 105 (see top of file).
    k = kernel(name, d)
    eta = 1e-4
    e = eta * k.h
    r = smooth_q(k) * k.h
    fd1 = (k.W(r + e) - k.W(r - e)) / (2 * e)
    fd2 = (k.dWdr(r + e) - k.dWdr(r - e)) / (2 * e)
    tol1 = (eta**2 / 6 * 15 + 10 * EPS / eta) * scale(k, 1)
    tol2 = (eta**2 / 6 * 105 + 10 * EPS * 1.25 / eta) * scale(k, 2)
    np.testing.assert_allclose(k.dWdr(r), fd1, rtol=0, atol=tol1)
    np.testing.assert_allclose(k.d2Wdr2(r), fd2, rtol=0, atol=tol2)


# --- 3. Laplacian against a finite-difference Laplacian in d dimensions ---------------------

def fd_laplacian(k: Kernel, x: np.ndarray, eta: float) -> np.ndarray:
    """sum_a [W(x + e e_a) - 2 W(x) + W(x - e e_a)] / e^2, with e = eta*h."""
    e = eta * k.h
    W = lambda y: k.W(np.linalg.norm(y, axis=-1))
    lap = -2 * k.dim * W(x)
    for a in range(k.dim):
        step = np.zeros(k.dim)
        step[a] = e
        lap = lap + W(x + step) + W(x - step)
    return lap / e**2


def random_points(k: Kernel, n: int, rng: np.random.Generator, q_lo: float = 0.2) -> np.ndarray:
    """n points with q_lo <= |x|/h <= support - 0.05, and |q - 1| > 0.05 for the cubic spline."""
    q = rng.uniform(q_lo, k.support / k.h - 0.05, 4 * n)
    if k.name == "cubic_spline":
        q = q[np.abs(q - 1.0) > 0.05]
    u = rng.normal(size=(q.size, k.dim))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    return (u * q[:, None] * k.h)[:n]


@pytest.mark.parametrize("name,d", ALL)
def test_laplacian_matches_finite_difference_laplacian(name, d):
    # Second difference per axis: error <= e^2/12 max|d^4 W/dx_a^4| + rounding ~ 16 eps max|W| / e^2;
    # |d^4 w(|x|)/dx^4| <= 100 for |x| >= 0.2 h (see top of file), summed over d axes.
    k = kernel(name, d)
    rng = np.random.default_rng(1234 + d)
    x = random_points(k, 300, rng)
    eta = 2e-4
    tol = d * (eta**2 / 12 * 100 + 16 * EPS / eta**2) * scale(k, 2)
    lap = k.lapW(np.linalg.norm(x, axis=1))
    np.testing.assert_allclose(lap, fd_laplacian(k, x, eta), rtol=0, atol=tol)


# --- 4. lecture slip 3: W'' is not the Laplacian in 2-D and 3-D ---------------------------

@pytest.mark.parametrize("name", KERNELS)
@pytest.mark.parametrize("d", [2, 3])
def test_second_derivative_alone_is_not_the_laplacian(name, d):
    # At q = 0.5 the dropped trace term (d-1) W'/r is 67-113 % of the true Laplacian for every kernel.
    k = kernel(name, d)
    r = 0.5 * k.h
    u = np.ones(d) / np.sqrt(d)  # off-axis, so no single axis carries the whole Laplacian
    fd = float(fd_laplacian(k, (r * u)[None, :], 2e-4)[0])
    assert abs(float(k.d2Wdr2(r)) - fd) > 0.10 * abs(fd)
    assert abs(float(k.lapW(r)) - fd) < 1e-5 * abs(fd)


@pytest.mark.parametrize("name", KERNELS)
def test_in_one_dimension_second_derivative_is_the_laplacian(name):
    k = kernel(name, 1)
    r = np.linspace(0.0, k.support * 1.1, 301)
    np.testing.assert_array_equal(k.lapW(r), k.d2Wdr2(r))


# --- 5. gradient: antisymmetric, radial, magnitude |W'| -----------------------------------

def point_pairs(d: int):
    # Coordinates within +-1.6 h: pair separations from 0 to beyond the support in every direction.
    coords = st.floats(-1.6 * H, 1.6 * H, allow_nan=False, allow_subnormal=False)
    return st.tuples(arrays(float, (8, d), elements=coords), arrays(float, (8, d), elements=coords))


@pytest.mark.parametrize("name,d", ALL)
@settings(max_examples=40, deadline=None, database=None)
@given(data=st.data())
def test_gradient_is_antisymmetric_and_radial(name, d, data):
    k = kernel(name, d)
    xi, xj = data.draw(point_pairs(d))
    dx = xi - xj
    r = np.linalg.norm(dx, axis=1)
    g_ij, g_ji = k.gradW(dx, r), k.gradW(-dx, r)
    assert g_ij.shape == (8, d)
    np.testing.assert_array_equal(g_ij, -g_ji)  # Newton's third law, exactly
    atol = 1e-12 * scale(k, 1)
    gnorm = np.linalg.norm(g_ij, axis=1)
    np.testing.assert_allclose(gnorm, np.abs(k.dWdr(r)), rtol=1e-12, atol=atol)
    # Parallel to dx and pointing from i towards j (W' <= 0): g . dx = -|g| |dx|. Hypothesis draws separations
    # down to 1e-163, where |g| |dx| falls below the smallest normal double and keeps no relative precision
    # (5e-324 against -0.0 was drawn): below finfo.tiny the two sides are compared as zero.
    np.testing.assert_allclose(np.sum(g_ij * dx, axis=1), -gnorm * r,
                               rtol=1e-12, atol=atol * np.max(r, initial=0) + np.finfo(float).tiny)


def test_gradient_rejects_wrong_dimension():
    with pytest.raises(ValueError):
        kernel("wendland_c2", 2).gradW(np.zeros((3, 3)), np.zeros(3))


# --- 6. W'/r at and near the origin -----------------------------------------------------

@pytest.mark.parametrize("name,d", ALL)
def test_dW_over_r_is_finite_and_continuous_at_origin(name, d):
    k = kernel(name, d)
    with np.errstate(all="raise"):  # a hidden division by r = 0 would raise here
        f0 = float(k.dW_over_r(0.0))
        g0 = k.gradW(np.zeros((1, d)), np.zeros(1))
    assert np.isfinite(f0) and f0 < 0
    np.testing.assert_array_equal(g0, 0.0)
    # From the closed forms, |(w'/q)(q) / (w'/q)(0) - 1| <= 1.5 q for q <= 1e-3
    # (steepest: Wendland C2 in 2-D/3-D, s^3 = 1 - 1.5 q + ...).
    q = np.array([1e-3, 1e-5, 1e-7])
    np.testing.assert_array_less(np.abs(k.dW_over_r(q * k.h) / f0 - 1.0), 1.5 * q + 1e-14)
    assert float(k.dW_over_r(1e-7 * k.h)) == pytest.approx(f0, rel=1e-6)
    r = np.linspace(0.1, k.support / k.h - 0.01, 50) * k.h
    np.testing.assert_allclose(k.dW_over_r(r), k.dWdr(r) / r, rtol=1e-13, atol=1e-15 * scale(k, 2))


# --- support and scalar inputs -------------------------------------------------------------

@pytest.mark.parametrize("name,d", ALL)
def test_zero_at_and_beyond_support(name, d):
    k = kernel(name, d)
    assert k.support == pytest.approx((3.0 if name == "gaussian" else 2.0) * H)
    r = k.support * np.array([1.0, 1.0 + 1e-12, 1.5, 10.0])
    for f in (k.W, k.dWdr, k.d2Wdr2, k.dW_over_r, k.lapW):
        np.testing.assert_array_equal(f(r), 0.0)
    assert float(k.W(k.support * (1 - 1e-9))) > 0.0
    assert np.shape(k.W(0.1)) == () and np.shape(k.W([0.1, 0.2])) == (2,)


# --- 7. continuous moment identities (radial integrals) -----------------------------------
#
# For radial W, d_a W = W'(r) x_a / r and, by isotropy, int x_a^2 g(r) d^dx = (1/d) int r^2 g(r) d^dx:
#   int x_a d_a W d^dx        = (S_d/d) int_0^R r^d W' dr            = -mass + S_d R^d W(R-)/d
#   int lapW d^dx             =  S_d int_0^R (r^(d-1) W')' dr        =  S_d R^(d-1) W'(R-)
#   int r^2 lapW d^dx         =  2 d mass + S_d R^(d+1) W'(R-) - 2 S_d R^d W(R-)
# (integration by parts, with lapW = r^(1-d) (r^(d-1) W')'). The boundary terms vanish for the
# compact kernels (W(2h) = W'(2h) = 0); for the truncated Gaussian they are its truncation error,
# evaluated here from the formula W(R-) = e^(-q_max^2) / (pi^(d/2) h^d).

def gaussian_edge(k: Kernel) -> tuple[float, float]:
    """(W, W') just inside the truncation radius, from the closed form; (0, 0) for compact kernels."""
    if k.name != "gaussian":
        return 0.0, 0.0
    w = math.exp(-k.q_max**2) / (math.pi ** (k.dim / 2) * k.h**k.dim)
    return w, -2.0 * k.q_max / k.h * w


@pytest.mark.parametrize("name,d", ALL)
def test_first_moment_of_gradient(name, d):
    k = kernel(name, d)
    w_edge, _ = gaussian_edge(k)
    R, S = k.support, SURFACE[d]
    expected = -k.mass() + S * R**d * w_edge / d
    assert radial_integral(k, k.dWdr, d) / d == pytest.approx(expected, abs=1e-8)
    if name != "gaussian":
        assert expected == -1.0


@pytest.mark.parametrize("name,d", ALL)
def test_moments_of_laplacian(name, d):
    k = kernel(name, d)
    w_edge, dw_edge = gaussian_edge(k)
    R, S = k.support, SURFACE[d]
    zeroth = radial_integral(k, k.lapW, d - 1)
    second = radial_integral(k, k.lapW, d + 1)
    assert zeroth * k.h**2 == pytest.approx(S * R ** (d - 1) * dw_edge * k.h**2, abs=1e-8)
    expected2 = 2 * d * k.mass() + S * R ** (d + 1) * dw_edge - 2 * S * R**d * w_edge
    assert second == pytest.approx(expected2, abs=1e-8)  # int x_a x_b lapW = 2 delta_ab (times mass)


# --- 8. lattice identities -----------------------------------------------------------------

def lattice_sums(k: Kernel, dx: float, radius: float | None = None):
    """S0 = sum_j V W(x_i - x_j), S1 = sum_j V (x_j - x_i) (x) gradW_ij, x_i = 0 on a cubic lattice.

    Sums over all lattice points with |x_j| < radius (default: the support), self included.
    """
    radius = k.support if radius is None else radius
    n = int(np.ceil(radius / dx))
    axis = np.arange(-n, n + 1) * dx
    x = np.stack(np.meshgrid(*[axis] * k.dim, indexing="ij"), axis=-1).reshape(-1, k.dim)
    r = np.linalg.norm(x, axis=1)
    x, r = x[r < radius], r[r < radius]
    V = dx**k.dim
    return V * k.W(r).sum(), V * (x.T @ k.gradW(-x, r))


@pytest.mark.parametrize(
    "h_over_dx,quoted", [(1.0, 1.0376), (1.3, 1.0105), (1.5, 1.0051), (2.0, 1.0012)]
)
def test_wendland_c2_2d_lattice_sum_reproduces_references(h_over_dx, quoted):
    k = kernel("wendland_c2", 2)
    s0, _ = lattice_sums(k, k.h / h_over_dx)
    assert s0 == pytest.approx(quoted, abs=1e-4)


@pytest.mark.parametrize("h_over_dx", [1.3, 1.5, 2.0])
@pytest.mark.parametrize("name,d", [(n, d) for n in COMPACT for d in DIMS])
def test_compact_lattice_sums_within_envelope(name, d, h_over_dx):
    # By Poisson summation, S - 1 = sum over reciprocal-lattice vectors k != 0 of the kernel's Fourier
    # transform at 2 pi k / dx. The cubic spline and Wendland C2 contain an |x|^3 term at the origin,
    # so their transforms decay as (kappa h)^-(d+3) (Wendland C4: faster, -(d+5)); the transform
    # oscillates, so the error is not monotone in h/dx (e.g. the 1-D cubic spline is exact at h/dx = 1
    # and 2), but its envelope falls as (dx/h)^(d+3). Bound: 2 % at h/dx = 1.5 (docs/physics.md: Wendland
    # C2 needs h/dx >= ~1.5 for 1 % on S0; S1, a derivative identity, carries about twice the error)
    # scaled by that envelope, 0.02 (1.5 dx/h)^(d+3).
    # Measured worst cases: 62-65 % of the bound (1-D Wendland C2 S1 at 1.5 and 2.0, 1-D cubic spline
    # S1 and 2-D Wendland C2 S1 at 1.3).
    k = kernel(name, d)
    s0, s1 = lattice_sums(k, k.h / h_over_dx)
    bound = 0.02 * (1.5 / h_over_dx) ** (d + 3)
    assert abs(s0 - 1.0) < bound
    np.testing.assert_array_less(np.abs(np.diag(s1) - 1.0), bound)
    off = s1 - np.diag(np.diag(s1))
    np.testing.assert_array_less(np.abs(off), 1e-14)  # zero by the lattice's reflection symmetry
    np.testing.assert_allclose(np.diag(s1), s1[0, 0], rtol=0, atol=1e-14)  # cubic symmetry


def theta(h_over_dx: float, second_moment: bool = False) -> float:
    """Poisson sums of the 1-D unit Gaussian g on a lattice, V = dx (Jacobi theta function).

    sum_j dx g(x_j) = sum_k exp(-(pi k h/dx)^2);
    sum_j dx (2 x_j^2/h^2) g(x_j) = sum_k (1 - 2 (pi k h/dx)^2) exp(-(pi k h/dx)^2).
    """
    a2 = (np.pi * np.arange(-5, 6) * h_over_dx) ** 2
    return float(np.sum((1 - 2 * a2 if second_moment else 1.0) * np.exp(-a2)))


@pytest.mark.parametrize("h_over_dx", [1.3, 1.5, 2.0])
@pytest.mark.parametrize("d", DIMS)
def test_gaussian_lattice_sums_are_poisson_minus_truncated_tail(d, h_over_dx):
    # The Gaussian is a product of 1-D Gaussians, so its lattice sums over the whole lattice are
    # products of theta functions: S0 = theta0^d, S1_xx = theta2 theta0^(d-1); their lattice error is
    # ~2d exp(-pi^2 (h/dx)^2) < 4e-7 here. The truncated kernel misses exactly the lattice points with
    # |x_j| >= q_max h, summed here from the closed form out to 10 h (remainder < e^-100).
    k = kernel("gaussian", d)
    dx = k.h / h_over_dx
    s0, s1 = lattice_sums(k, dx)
    n = int(np.ceil(10 * k.h / dx))
    x = np.array(list(itertools.product(np.arange(-n, n + 1) * dx, repeat=d)))
    r2 = np.sum(x * x, axis=1)
    r = np.sqrt(r2)
    tail = ~((r < k.support) & (r / k.h < k.q_max))  # the module's convention: W = 0 there
    g = dx**d * np.exp(-r2[tail] / k.h**2) / (np.pi ** (d / 2) * k.h**d)
    t0, t2 = theta(h_over_dx), theta(h_over_dx, second_moment=True)
    assert s0 == pytest.approx(t0**d - g.sum(), abs=1e-13)
    s1_tail = np.sum(2 * x[tail, 0] ** 2 / k.h**2 * g)
    assert s1[0, 0] == pytest.approx(t2 * t0 ** (d - 1) - s1_tail, abs=1e-13)
    np.testing.assert_array_less(np.abs(s1 - np.diag(np.diag(s1))), 1e-14)
    if h_over_dx == 1.5:  # the 2 % requirement, for every kernel: the Gaussian's error is its truncation
        assert abs(s0 - 1) < 0.02 and abs(s1[0, 0] - 1) < 0.02


# --- 9. validation -------------------------------------------------------------------------

def test_kernel_names():
    assert KERNELS == ("gaussian", "cubic_spline", "wendland_c2", "wendland_c4")


def test_unknown_name_lists_allowed_values():
    with pytest.raises(ValueError) as err:
        make_kernel("quintic", 2, 0.1)
    for name in KERNELS:
        assert name in str(err.value)


@pytest.mark.parametrize("dim", [0, 4, -1, 2.5, True])
def test_bad_dimension(dim):
    with pytest.raises(ValueError):
        make_kernel("wendland_c2", dim, 0.1)


@pytest.mark.parametrize("h", [0.0, -0.1, float("nan"), float("inf")])
def test_bad_smoothing_length(h):
    with pytest.raises(ValueError):
        make_kernel("cubic_spline", 2, h)


@pytest.mark.parametrize("q_max", [0.0, -3.0])
def test_bad_truncation(q_max):
    with pytest.raises(ValueError):
        make_kernel("gaussian", 2, 0.1, q_max=q_max)
