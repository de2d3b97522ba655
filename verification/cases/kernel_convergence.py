"""Convergence of the kernel approximation: a smooth field, its gradient and its Laplacian on a
regular and on a jittered lattice, for every kernel in 1-3 D, as dx halves at fixed h/dx.

The field is f(x) = prod_a sin(2 pi x_a + phi_a) in the periodic unit box (no boundaries), with
its exact gradient and Laplacian (-d (2 pi)^2 f). Particles sit on the cell-centred lattice of
spacing dx = 1/n (``sph.core.state.lattice``), or on that lattice displaced by a uniform random
fraction of dx per axis (like ``fluid.jitter``). Every SPH sum is centred at a target particle i
over its neighbours j (minimum image), with r_ij = x_i - x_j and gradW_ij = dW/dx_i:

- ``value``:    sum_j f_j W_ij / sum_j W_ij, the lecture's step-6 interpolation with Shepard
  normalisation (on a regular lattice the same as V_j = m_j / rho_j with summation density);
- ``gradient``: sum_j V (f_j - f_i) gradW_ij with V = dx^d / S0 (the volume m / rho0 of a particle
  at rest density, ``sph.core.state.rest_mass``): the difference form of the lecture's gradient;
- ``gradient_corrected``: the same, multiplied by the inverse of the first moment
  sum_j V (x_j - x_i) (x) gradW_ij (Bonet & Lok 1999), exact for linear fields on any particles;
- ``laplacian``: 2 sum_j V (f_i - f_j) (r_ij . gradW_ij) / r_ij^2 (Brookshaw 1985; the operator of
  the Morris et al. 1997 viscosity);
- ``laplacian_corrected``: the same divided by its value for |x - x_i|^2 / (2 d), whose Laplacian
  is 1: a scalar renormalisation in the spirit of Fatehi & Manzari (2011).

The error is the relative RMS over the target particles, ||A_SPH - A||_2 / ||A||_2 (all particles
up to MAX_TARGETS, else a fixed random sample of them).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial import cKDTree

from sph.core.registry import KERNELS
from sph.core.state import lattice
from sph.driver.plotting import pyplot
from sph.reference.kernels import make_kernel
from sph.verification.case import Check, Context, Outcome, markdown_table, order_fit, pairwise_orders, save_figure

NAME = "kernel_convergence"
TITLE = "Kernel approximation of a smooth field, its gradient and Laplacian: observed order against dx"
WHAT = ("f = prod_a sin(2 pi x_a + phi_a) in the periodic unit box, sampled on a regular lattice of dx = 1/n "
        "(1-D and 2-D: n = 16, 32, 64, 128; 3-D: 12, 24, 48, 96) at fixed h/dx = 1.3, for every kernel (the "
        "Gaussian truncated at q = 3). The relative RMS errors of the Shepard-normalised interpolation, the "
        "corrected gradient (Bonet & Lok 1999) and the renormalised Brookshaw Laplacian fall at second "
        "order on the regular lattice: the kernel's smoothing error is O(h^2) for a symmetric kernel, and "
        "with h/dx fixed the lattice's own error is O(dx^2) once the normalisation has removed its "
        "zeroth-order part (the lattice's symmetry cancels the odd terms). Check: the least-squares order "
        "within 0.3 of 2, every kernel and dimension. Reported, not checked: the uncorrected gradient and "
        "Laplacian (their lattice moments are not 1 at fixed h/dx: a resolution-independent floor, order -> 0; "
        "Quinlan, Basa & Lastiwka 2006) and the same sums on a lattice jittered by up to 0.1 dx.")

PHASE = (0.3, 0.7, 1.1)        # phi_a: keeps the field's zero lines off the lattice rows
JITTER = 0.1                   # jittered lattice: uniform displacement in [-0.1, 0.1] dx per axis
MAX_TARGETS = 8192             # target particles per evaluation (a fixed random sample beyond it)
H_OVER_DX = 1.3
Q_MAX = 3.0                    # the Gaussian's truncation radius
# the sums of the module docstring: name -> what it is (also what ``sph converge kernel_interpolation`` reports)
ERRORS = {"value": "Shepard-normalised interpolation", "gradient": "difference-form gradient",
          "gradient_corrected": "first-moment corrected gradient (Bonet & Lok 1999)",
          "laplacian": "Brookshaw / Morris Laplacian",
          "laplacian_corrected": "Brookshaw Laplacian renormalised on |x - x_i|^2"}
OPERATORS = tuple(ERRORS)
CHECKED = ("value", "gradient_corrected", "laplacian_corrected")
LATTICES = {"regular": 0.0, "jittered": JITTER}
# 3-D starts at 12: its field has |k| = 2 pi sqrt(3), and at n = 8 k h = 1.8 is far from asymptotic
PER_SIDE = {1: (16, 32, 64, 128), 2: (16, 32, 64, 128), 3: (12, 24, 48, 96)}
ORDER_TOL = 0.3

# Expected order of each sum at fixed h/dx, with where it comes from.
_SMOOTHING = "smoothing error O(h^2) of a symmetric kernel (Monaghan 2005, Quinlan et al. 2006)"
EXPECTED: dict[tuple[str, str], tuple[float, str]] = {
    ("regular", "value"): (2.0, _SMOOTHING + "; lattice error O(dx^2) after the normalisation removes "
                                "its zeroth-order part, odd terms cancel by the lattice's symmetry"),
    ("regular", "gradient_corrected"): (2.0, _SMOOTHING + "; exact for linear fields (Bonet & Lok 1999), "
                                             "the quadratic lattice term cancels by symmetry"),
    ("regular", "laplacian_corrected"): (2.0, _SMOOTHING + "; renormalised on |x - x_i|^2, the lattice's "
                                              "second moment no longer enters"),
    # The uncorrected operators keep the lattice moments of a fixed h/dx (S1/S0 != I for the gradient,
    # the second moment != 1 for the Laplacian): an error floor independent of dx (Quinlan et al.
    # 2006, "discretisation error" at fixed h/dx); the order is ~2 while the smoothing error dominates
    # and tends to 0 once the floor is reached.
    ("regular", "gradient"): (0.0, "asymptotically: the lattice first moment S1/S0 != I at fixed h/dx is a floor "
                                   "(Quinlan et al. 2006); ~2 while the smoothing error still dominates"),
    ("regular", "laplacian"): (0.0, "asymptotically: the lattice second moment != 1 at fixed h/dx is a floor "
                                    "(Quinlan et al. 2006); ~2 while the smoothing error still dominates"),
    # On a disordered lattice no symmetry cancels the odd terms: a random error of size
    # jitter dx |grad f| per neighbour sum, first order for the value and the corrected gradient
    # (the O(h^2) smoothing error still dominates at these resolutions, so the observed order lies
    # between 1 and 2), zeroth order for the uncorrected gradient, and for the Laplacians the residual
    # first moment sum_j V (x_j - x_i) W'/r ~ jitter / h times grad f: an error growing as 1/dx
    # (Fatehi & Manzari 2011, "Error estimation in SPH and a new scheme for second derivatives").
    ("jittered", "value"): (1.0, "disorder error ~ jitter dx |grad f| (asymptotic; smoothing O(h^2) dominates here)"),
    ("jittered", "gradient_corrected"): (1.0, "exact for linear fields, disorder error ~ h |grad grad f| "
                                              "(asymptotic; smoothing O(h^2) dominates here)"),
    ("jittered", "gradient"): (0.0, "asymptotically: disorder and the lattice moment leave an O(1) floor"),
    ("jittered", "laplacian"): (-1.0, "first moment ~ jitter/h left by disorder: error ~ 1/dx (Fatehi & Manzari 2011)"),
    ("jittered", "laplacian_corrected"): (-1.0, "renormalisation does not remove the first-moment residual: ~ 1/dx"),
}


def field(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """f = prod_a sin(2 pi x_a + phi_a), its gradient (N, d) and its Laplacian -d (2 pi)^2 f."""
    d = x.shape[1]
    s = [np.sin(2 * np.pi * x[:, a] + PHASE[a]) for a in range(d)]
    c = [np.cos(2 * np.pi * x[:, a] + PHASE[a]) for a in range(d)]
    f = np.prod(s, axis=0)
    grad = np.stack([2 * np.pi * c[a] * np.prod([s[b] for b in range(d) if b != a], axis=0)
                     for a in range(d)], axis=1)
    return f, grad, -d * (2 * np.pi) ** 2 * f


def particles(n: int, dim: int, jitter: float, seed: int = 0) -> np.ndarray:
    """The cell-centred lattice of n^d particles in the unit box, displaced by up to jitter dx per axis."""
    x = lattice((0.0,) * dim, (1.0,) * dim, 1.0 / n)
    if jitter > 0:
        x = x + np.random.default_rng(seed).uniform(-1, 1, size=x.shape) * jitter / n
    return np.mod(x, 1.0)


def lattice_sum(kernel, dx: float) -> float:
    """S0 = sum_j dx^d W(|x_j|) over the infinite regular lattice (the normalisation of rest_mass)."""
    reach = int(math.ceil(kernel.support / dx)) + 1
    axes = np.meshgrid(*([np.arange(-reach, reach + 1) * dx] * kernel.dim), indexing="ij")
    r = np.sqrt(sum(a**2 for a in axes)).ravel()
    return float(dx**kernel.dim * kernel.W(r).sum())


def minimum_n(kernel_name: str, h_over_dx: float, q_max: float = Q_MAX) -> int:
    """The smallest n per side whose kernel support stays below half the unit box (one image only)."""
    return int(math.floor(2 * KERNELS[kernel_name].support_q(q_max) * h_over_dx)) + 1


def operator_errors(kernel_name: str, dim: int, n: int, h_over_dx: float = H_OVER_DX,
                    jitter: float = 0.0, q_max: float = Q_MAX) -> dict[str, float]:
    """Relative RMS error of each operator of the module docstring at spacing dx = 1/n."""
    if n < minimum_n(kernel_name, h_over_dx, q_max):
        raise ValueError(f"n = {n} per side is too coarse for {kernel_name} at h/dx = {h_over_dx:g}: the "
                         f"kernel support reaches past half the periodic box (need n >= "
                         f"{minimum_n(kernel_name, h_over_dx, q_max)})")
    dx = 1.0 / n
    kernel = make_kernel(kernel_name, dim, h_over_dx * dx, q_max)
    x = particles(n, dim, jitter)
    targets = np.arange(len(x))
    if len(x) > MAX_TARGETS:
        targets = np.sort(np.random.default_rng(1).choice(len(x), MAX_TARGETS, replace=False))
    lists = cKDTree(x, boxsize=1.0).query_ball_point(x[targets], kernel.support, return_sorted=False)
    count = np.array([len(j) for j in lists])
    i = np.repeat(np.arange(len(targets)), count)          # index into targets
    j = np.concatenate([np.asarray(js, dtype=np.int64) for js in lists])
    rij = x[targets][i] - x[j]
    rij -= np.round(rij)                                   # minimum image in the unit box
    r = np.linalg.norm(rij, axis=1)
    f, grad, lap = field(x)
    ft, gt, lt = f[targets], grad[targets], lap[targets]

    def total(values: np.ndarray) -> np.ndarray:           # sum over j for every target
        return np.bincount(i, weights=values, minlength=len(targets))

    V = dx**dim / lattice_sum(kernel, dx)
    W, gradW = kernel.W(r), kernel.gradW(rij, r)
    df = f[j] - ft[i]
    value = total(W * f[j]) / total(W)
    gradient = np.stack([total(V * df * gradW[:, a]) for a in range(dim)], axis=1)
    # first moment M_ab = sum_j V (x_j - x_i)_a gradW_b; sum_j V df gradW = M^T grad f for linear f
    moment = np.stack([np.stack([total(-V * rij[:, a] * gradW[:, b]) for b in range(dim)], axis=1)
                       for a in range(dim)], axis=1)
    corrected = np.linalg.solve(np.transpose(moment, (0, 2, 1)), gradient[..., None])[..., 0]
    pair = 2 * V * np.einsum("pa,pa->p", rij, gradW) / np.where(r > 0, r, 1.0) ** 2  # 0 for the self pair
    laplacian = total(-df * pair)
    quadratic = total(-r**2 * pair)                         # the operator on |x - x_i|^2: exact 2 d
    return {"value": _relative(value, ft), "gradient": _relative(gradient, gt),
            "gradient_corrected": _relative(corrected, gt), "laplacian": _relative(laplacian, lt),
            "laplacian_corrected": _relative(laplacian * 2 * dim / quadratic, lt)}


def measure(point: dict) -> dict:
    """A study point (kernel, dim, lattice, dx = 1/n, h_over_dx, q_max): its errors (ERRORS) and particles."""
    n = round(1.0 / point["dx"])
    errors = operator_errors(point["kernel"], point["dim"], n, point["h_over_dx"], LATTICES[point["lattice"]],
                             point.get("q_max", Q_MAX))
    return {"errors": errors, "steps": 0, "particles": n ** point["dim"]}


def expected_order(point: dict, error: str) -> tuple[float, str]:
    """The order EXPECTED for the point's lattice and this sum, and its source."""
    return EXPECTED[(point["lattice"], error)]


def _relative(approx: np.ndarray, exact: np.ndarray) -> float:
    """||approx - exact||_2 / ||exact||_2 over the targets (vectors: the Euclidean norm per target)."""
    return float(np.sqrt(np.sum((approx - exact) ** 2) / np.sum(exact**2)))


def sweep(per_side: dict[int, tuple[int, ...]], kernels=KERNELS, lattices=LATTICES) -> list[dict]:
    """Every kernel, dimension and lattice at every resolution: one row of errors per combination."""
    rows = []
    for dim, ns in per_side.items():
        for name in kernels:
            for lattice_name in lattices:
                errors = [operator_errors(name, dim, n, jitter=LATTICES[lattice_name]) for n in ns]
                for op in OPERATORS:
                    e = [err[op] for err in errors]
                    dxs = [1.0 / n for n in ns]
                    rows.append({"kernel": name, "dim": dim, "lattice": lattice_name, "operator": op,
                                 "dx": dxs, "error": e, "order": order_fit(dxs, e),
                                 "pairwise": pairwise_orders(dxs, e),
                                 "expected": EXPECTED[(lattice_name, op)][0]})
    return rows


def plot(ctx: Context, rows: list[dict]) -> str:
    plt = pyplot()

    dims = sorted({r["dim"] for r in rows})
    fig, axes = plt.subplots(len(OPERATORS), len(dims), figsize=(4.2 * len(dims), 2.9 * len(OPERATORS)),
                             squeeze=False)
    colours = dict(zip(KERNELS, ("C0", "C1", "C2", "C3")))
    for r in rows:
        ax = axes[OPERATORS.index(r["operator"]), dims.index(r["dim"])]
        ax.loglog(r["dx"], r["error"], "o-" if r["lattice"] == "regular" else "s--", ms=3, lw=1,
                  color=colours[r["kernel"]], alpha=1.0 if r["lattice"] == "regular" else 0.6,
                  label=f"{r['kernel']} {r['lattice']}: {r['order']:.2f}")
    for k, op in enumerate(OPERATORS):
        for c, d in enumerate(dims):
            ax = axes[k, c]
            ref = next(r for r in rows if r["dim"] == d and r["operator"] == op and r["lattice"] == "regular")
            dx = np.array(ref["dx"])
            ax.loglog(dx, ref["error"][-1] * (dx / dx[-1]) ** 2, "k:", lw=1, label="slope 2")
            ax.set_title(f"{op}, {d}-D", fontsize=9)
            ax.set_xlabel("dx")
            ax.set_ylabel("relative RMS error")
            ax.grid(alpha=0.3, which="both")
            ax.legend(fontsize=5.5, ncol=2)
    fig.suptitle(f"Kernel approximation of prod sin(2 pi x_a + phi_a), h/dx = {H_OVER_DX} (o-: regular lattice, "
                 f"s--: jittered by {JITTER} dx); legend: least-squares order")
    fig.tight_layout()
    return save_figure(fig, ctx, "kernel_convergence.png")


def run(ctx: Context) -> Outcome:
    per_side = ctx.pick({1: PER_SIDE[1], 2: PER_SIDE[2], 3: PER_SIDE[3][:3]}, PER_SIDE)
    rows = sweep(per_side)
    checks, table = [], []
    for r in rows:
        checked = r["lattice"] == "regular" and r["operator"] in CHECKED
        if checked:
            checks.append(Check(f"{r['kernel']}_{r['dim']}d_{r['operator']}_order_deviation",
                                abs(r["order"] - r["expected"]), ORDER_TOL,
                                note=f"order {r['order']:.3f} (expected {r['expected']:g}); pairwise "
                                     + ", ".join(f"{p:.2f}" for p in r["pairwise"])))
        table.append([r["kernel"], r["dim"], r["lattice"], r["operator"], f"{r['expected']:g}",
                      f"{r['order']:.2f}", ", ".join(f"{p:.2f}" for p in r["pairwise"]),
                      f"{r['error'][0]:.3g}", f"{r['error'][-1]:.3g}", "yes" if checked else "no"])
    sizes = "; ".join(f"{d}-D n = {', '.join(map(str, ns))}" for d, ns in per_side.items())
    notes = (f"Resolutions: {sizes} (dx = 1/n), h/dx = {H_OVER_DX}. Expected orders and their sources: "
             + "; ".join(f"{lat} {op}: {o:g} ({src})" for (lat, op), (o, src) in EXPECTED.items())
             + (". Quick profile: 3-D up to n = 48." if ctx.quick else "."))
    metrics = {"h_over_dx": H_OVER_DX, "jitter": JITTER, "per_side": {str(d): list(ns) for d, ns in per_side.items()},
               "series": rows}
    return Outcome(checks=checks, figures=[plot(ctx, rows)], metrics=metrics, notes=notes,
                   table=markdown_table(["kernel", "d", "lattice", "operator", "expected", "observed (LSQ)",
                                         "pairwise", "error coarsest", "error finest", "checked"], table))
