"""The particle state shared by both engines, and its construction from a validated Scene.

Particles are stored fluid first, then walls. Each carries a stable ``id`` (its index at
creation), so that engines which reorder particles internally can still be compared one to one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from sph.core import expressions
from sph.core.files import Array, InputError, read_npz
from sph.core.registry import KERNELS
from sph.core.scene import AXES, Block, Scene, SceneError


@dataclass
class State:
    """Positions x (N, d), velocities v (N, d), masses m (N,), the wall flag, ids and the clock.

    ``a`` is the acceleration of the last force evaluation; the leapfrog integrator reuses it
    (kick-drift-kick with one evaluation per step), so it is part of the state for checkpoints.
    With continuity density (``discretisation.density = "continuity"``) the state also carries
    every particle's density ``rho`` (N,), which the integrator advances; with summation density it
    is None: rho follows from x.
    """
    x: np.ndarray
    v: np.ndarray
    m: np.ndarray
    is_wall: np.ndarray
    id: np.ndarray
    t: float = 0.0
    step: int = 0
    a: np.ndarray | None = field(default=None, repr=False)
    rho: np.ndarray | None = field(default=None, repr=False)

    ARRAYS = ("x", "v", "m", "is_wall", "id")
    OPTIONAL = ("a", "rho")  # per-particle arrays that a state may carry

    @property
    def n(self) -> int:
        return len(self.m)

    @property
    def dim(self) -> int:
        return self.x.shape[1]

    @property
    def fluid(self) -> np.ndarray:
        return ~self.is_wall

    @property
    def n_fluid(self) -> int:
        return int(np.count_nonzero(~self.is_wall))

    @property
    def max_fluid_speed(self) -> float:
        """max |v_i| over the fluid, 0 without fluid (the time step's |v|max, particle shifting's U)."""
        return max_norm(self.v, self.fluid)

    def arrays(self) -> dict[str, np.ndarray]:
        """Every per-particle array the state holds, by name (the optional ones where present)."""
        names = self.ARRAYS + tuple(k for k in self.OPTIONAL if getattr(self, k) is not None)
        return {k: getattr(self, k) for k in names}

    def copy(self) -> "State":
        return replace(self, **{k: a.copy() for k, a in self.arrays().items()})

    def permuted(self, order: np.ndarray, gather=None) -> None:
        """Reorder every particle array in place by ``order`` (state[k] = old state[order[k]]);
        ``gather(array, order)`` may replace plain indexing (the fast engine's parallel copy)."""
        for name, array in self.arrays().items():
            setattr(self, name, gather(array, order) if gather is not None else array[order])


def masked_max(values: np.ndarray, where: np.ndarray) -> float:
    """max of ``values`` where ``where`` holds, 0 if none. The largest of all is the answer when
    ``where`` holds there, which is the common case and costs a fraction of the masked reduction
    (a NaN is the largest of all: it is returned when ``where`` holds at it, as the masked max would)."""
    if len(values):
        top = int(np.argmax(values))
        if where[top]:
            value = float(values[top])
            return 0.0 if value < 0.0 else value  # the masked reduction starts from 0 (NaN stays NaN)
    return float(np.max(values, where=where, initial=0.0))


def max_norm(vectors: np.ndarray, where: np.ndarray) -> float:
    """max |vectors_i| over the rows where ``where`` holds, 0 if none (no copies of the (N, d) array)."""
    return math.sqrt(masked_max(np.einsum("ij,ij->i", vectors, vectors), where))


def lattice_shape(lower: tuple[float, ...], upper: tuple[float, ...], dx: float) -> tuple[int, ...]:
    """Points per axis of the cell-centred lattice of spacing dx filling [lower, upper] (at least 1)."""
    return tuple(max(1, int(round((hi - lo) / dx))) for lo, hi in zip(lower, upper))


def lattice_axes(lower: tuple[float, ...], upper: tuple[float, ...], dx: float) -> list[np.ndarray]:
    """The coordinates lower + (i + 1/2) dx of that lattice, per axis."""
    return [lo + (np.arange(n) + 0.5) * dx for lo, n in zip(lower, lattice_shape(lower, upper, dx))]


def lattice_count(lower: tuple[float, ...], upper: tuple[float, ...], dx: float) -> int:
    """How many points ``lattice`` lays, without laying them."""
    return math.prod(lattice_shape(lower, upper, dx))


def ball_count(dim: int, radius: float, dx: float) -> float:
    """Lattice points of spacing dx within a ball of the radius: the neighbours of a particle."""
    volume = {1: 2 * radius, 2: math.pi * radius**2, 3: 4 / 3 * math.pi * radius**3}[dim]
    return volume / dx**dim


WORKING_BYTES = 64 * 2**20  # beyond the arrays: compiled code loaded, NumPy temporaries (measured 30-60 MiB)


def state_bytes(n: int, dim: int) -> int:
    """Memory of the State and of what every engine keeps beside it per particle: rho, p, the
    watchdog's copy of the last good state, the integrator's intermediate x, v, a, the copies a
    particle sort makes (measured: 2-D dam break, 2 M particles, fast engine, 511 bytes a particle
    in all, neighbour list included), and the fixed working memory of a step."""
    return n * 8 * (12 * dim + 20) + WORKING_BYTES


def _product(axes: list[np.ndarray]) -> np.ndarray:
    """All points of the axes' product, in C order (the last axis fastest)."""
    mesh = np.meshgrid(*axes, indexing="ij")
    return np.stack([c.ravel() for c in mesh], axis=1)


def lattice(lower: tuple[float, ...], upper: tuple[float, ...], dx: float) -> np.ndarray:
    """Cell-centred lattice points lower + (i + 1/2) dx filling the box [lower, upper]."""
    return _product(lattice_axes(lower, upper, dx))


def rest_mass(scene: Scene) -> float:
    """Particle mass that makes summation density exactly rho0 on an undisturbed lattice.

    The lecture leaves masses open; m = rho0 dx^d ("volume") gives rho0 times the kernel's lattice
    sum sum_j dx^d W_ij (1.0105 for Wendland C2 at h/dx = 1.3 in 2-D), a 7 % stiffness offset in the
    Tait pressure. Dividing by the lattice sum removes that offset, so a lattice at rest has p = 0.
    With continuity density the state starts at rho0 whatever the kernel, so the mass that goes with
    it is rho0 dx^d (mass = density x volume, and the column's surface is where its mass puts it).
    """
    disc = scene.discretisation
    if disc.density == "continuity":
        return scene.fluid.rho0 * disc.dx**scene.dim
    kernel = KERNELS[disc.kernel]
    reach = int(math.ceil(disc.support / disc.dx)) + 1
    offsets = np.arange(-reach, reach + 1) * disc.dx
    mesh = np.meshgrid(*([offsets] * scene.dim), indexing="ij")
    r = np.sqrt(sum(c**2 for c in mesh)).ravel()
    return scene.fluid.rho0 / float(np.sum(kernel.value(r, scene.dim, disc.h, disc.q_max)))


def _block_velocity(block: Block, x: np.ndarray) -> np.ndarray:
    if block.velocity is None:
        return np.zeros_like(x)
    return np.stack([expressions.evaluate(c, x) for c in block.velocity], axis=1)


def wall_layers(scene: Scene) -> int:
    """Layers of wall particles: enough to fill the kernel support (or as the scene says)."""
    walls = scene.walls
    if walls is not None and walls.layers is not None:
        return walls.layers
    return int(math.ceil(scene.discretisation.support / scene.discretisation.dx - 1e-9))


def _container_shell(scene: Scene) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """The lattice axes of the container grown by the wall layers on each closed face, and per axis
    which coordinates lie inside the container (all of them on a periodic axis: it has no faces)."""
    c = scene.walls.container
    dx = scene.discretisation.dx
    thick = wall_layers(scene) * dx
    lower, upper = list(c.lower), list(c.upper)
    for a in range(scene.dim):
        if scene.periodic[a]:
            lower[a], upper[a] = scene.domain.lower[a], scene.domain.upper[a]
            continue
        if f"-{AXES[a]}" not in c.open:
            lower[a] -= thick
        if f"+{AXES[a]}" not in c.open:
            upper[a] += thick
    axes = lattice_axes(tuple(lower), tuple(upper), dx)
    inside = [np.ones(len(q), bool) if scene.periodic[a] else (q > c.lower[a]) & (q < c.upper[a])
              for a, q in enumerate(axes)]
    return axes, inside


def container_walls(scene: Scene) -> np.ndarray:
    """Wall particles in `layers` lattice layers outside each closed, non-periodic container face.

    The points of the grown box's lattice that are not inside the container, in the lattice's C
    order, laid directly: a point is in the shell if its first coordinate is outside (then the
    whole cross-section) or if the rest of it is in the cross-section's shell, so no full lattice
    of the box is ever built (a 1 m box at dx = 2e-4 is 1e8 points, its shell 1e5)."""
    axes, inside = _container_shell(scene)
    return _shell(axes, inside)


def _shell(axes: list[np.ndarray], inside: list[np.ndarray]) -> np.ndarray:
    if len(axes) == 1:
        return axes[0][~inside[0], None]
    whole, rest = _product(axes[1:]), _shell(axes[1:], inside[1:])
    rows = []
    for q, within in zip(axes[0], inside[0]):  # a first coordinate inside: only the cross-section's shell
        part = rest if within else whole
        rows.append(np.column_stack([np.full(len(part), q), part]))
    return np.concatenate(rows) if rows else np.zeros((0, len(axes)))


def count_particles(scene: Scene) -> tuple[int, int]:
    """(fluid, wall) particle counts of a scene, counted from its geometry, not built (preflight)."""
    dx = scene.discretisation.dx
    if scene.fluid.particles is not None:
        fluid = len(read_particles(scene)[2])
    else:
        fluid = sum(lattice_count(b.lower, b.upper, dx) for b in scene.fluid.block)
    walls = 0
    if scene.walls is not None:
        walls = sum(lattice_count(b.lower, b.upper, dx) for b in scene.walls.block)
        if scene.walls.container is not None:
            axes, inside = _container_shell(scene)
            walls += math.prod(len(q) for q in axes) - math.prod(int(np.count_nonzero(m)) for m in inside)
    return fluid, walls


def _column(scene: Scene, block: Block, x: np.ndarray) -> tuple[int, float, float, float, np.ndarray]:
    """(axis, up sign, bottom, height, y0 above the bottom) of a hydrostatic block's lattice points."""
    g = np.asarray(scene.effects.gravity.g, dtype=float)
    axis = int(np.flatnonzero(g)[0])
    sign = -np.sign(g[axis])  # "up" is against gravity
    bottom, top = (block.lower[axis], block.upper[axis]) if sign > 0 else (block.upper[axis], block.lower[axis])
    return axis, sign, bottom, abs(top - bottom), sign * (x[:, axis] - bottom)


def tait_depth_factor(scene: Scene, depth: np.ndarray) -> np.ndarray:
    """u = 1 + rho0 |g| s / k at depth s of fluid of density rho0 above: rho = rho0 u^(1/gamma)."""
    return 1.0 + scene.fluid.rho0 * float(np.linalg.norm(scene.effects.gravity.g)) / scene.k * depth


def hydrostatic_compression(scene: Scene, block: Block, x: np.ndarray) -> np.ndarray:
    """Move lattice points along gravity so that the column starts in Tait hydrostatic balance.

    The mass per area above a point at lattice depth s = H0 - y0 is rho0 s, so p = rho0 g s exactly,
    and rho = rho0 (1 + (p - p_b)/k)^(1/gamma) (docs/physics.md). Each layer is thinned by rho0 / rho:
    y = integral_0^y0 rho0/rho dy0' = [u(0)^(1-1/gamma) - u(y0)^(1-1/gamma)] / (a (1 - 1/gamma)),
    u(y0) = 1 + a (H0 - y0), a = rho0 g / k, measured from the block's bottom against gravity.
    """
    axis, sign, bottom, total, height = _column(scene, block, x)
    e = 1.0 - 1.0 / scene.effects.pressure.gamma
    a = tait_depth_factor(scene, np.array(1.0)) - 1.0
    u = lambda y0: tait_depth_factor(scene, total - y0)  # noqa: E731
    compressed = (u(0.0) ** e - u(height) ** e) / (a * e)
    out = x.copy()
    out[:, axis] = bottom + sign * compressed
    return out


def initial_density(scene: Scene, x_f: np.ndarray, x_w: np.ndarray) -> np.ndarray:
    """The density a continuity-density state starts from, fluid then walls [kg/m^3].

    rho0 everywhere (the rest mass makes summation density rho0 on a lattice), except below the
    top of hydrostatic blocks: there the Tait density rho0 u^(1/gamma) of the depth, in the fluid
    (by its lattice depth, as laid) and in the wall particles beneath it (by their depth below the
    highest hydrostatic top), so that a column and its floor start in balance."""
    rho0 = scene.fluid.rho0
    rho = np.full(len(x_f) + len(x_w), rho0)
    tops, start = [], 0
    blocks = scene.fluid.block if scene.fluid.particles is None else ()
    for block in blocks:
        count = lattice_count(block.lower, block.upper, scene.discretisation.dx)
        if block.hydrostatic:
            x0 = lattice(block.lower, block.upper, scene.discretisation.dx)
            axis, sign, bottom, total, height = _column(scene, block, x0)
            gamma = scene.effects.pressure.gamma
            rho[start:start + count] = rho0 * tait_depth_factor(scene, total - height) ** (1.0 / gamma)
            tops.append((axis, sign, bottom + sign * total))
        start += count
    if tops and len(x_w):
        axis, sign, top = max(tops, key=lambda t: t[1] * t[2])
        depth = np.maximum(sign * (top - x_w[:, axis]), 0.0)
        rho[len(x_f):] = rho0 * tait_depth_factor(scene, depth) ** (1.0 / scene.effects.pressure.gamma)
    return rho


PARTICLE_FILE = {"x": Array("real", ("N", "d")), "v": Array("real", ("N", "d")), "m": Array("real", ("N",))}


def read_particles(scene: Scene) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """x, v, m from the scene's fluid.particles .npz (relative to the scene file), all checked:
    real and finite, lengths that agree, masses > 0, no two particles at one point (near ones are
    allowed: the hard case `coincident` starts a pair 1e-8 dx apart)."""
    name = scene.fluid.particles
    path = Path(scene.source).parent / name if scene.source else Path(name)
    try:
        arrays = read_npz(path, "particle file (arrays x, v, m)", PARTICLE_FILE, sizes={"d": scene.dim}, extra="*")
    except InputError as e:  # named by the scene key that points at the file
        raise SceneError("fluid.particles", str(e)) from None
    x, v, m = arrays["x"], arrays["v"], arrays["m"]
    if len(m) == 0:
        raise SceneError("fluid.particles", f"{path} holds no particles")
    bad = m <= 0
    if np.any(bad):
        k = int(np.argmax(bad))
        raise SceneError("fluid.particles", f"{path} (m): every mass must be > 0; {int(bad.sum())} are not "
                         f"(m[{k}] = {float(m[k])!r})")
    pairs = cKDTree(x).query_pairs(0.0, output_type="ndarray")  # exactly one point, twice
    if len(pairs):
        i, j = (int(k) for k in pairs[0])
        raise SceneError("fluid.particles", f"{path} (x): {len(np.unique(pairs))} particles share their position "
                         f"with another, e.g. x[{i}] and x[{j}] at {x[i].tolist()}; two particles at one point "
                         f"feel no force from each other (grad W(0) = 0) and never part")
    return x, v, m


def _fluid_particles(scene: Scene) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    if scene.fluid.particles is not None:
        return read_particles(scene)
    xs, vs = [], []
    for k, block in enumerate(scene.fluid.block):
        x = lattice(block.lower, block.upper, scene.discretisation.dx)
        if block.hydrostatic:
            x = hydrostatic_compression(scene, block, x)
        v = _block_velocity(block, x)
        if not np.all(np.isfinite(v)):
            i = int(np.argmax(~np.all(np.isfinite(v), axis=1)))
            raise SceneError(f"fluid.block[{k}].velocity", f"is not finite at {x[i].tolist()}: {v[i].tolist()}")
        xs.append(x)
        vs.append(v)
    return np.concatenate(xs), np.concatenate(vs), None


def make_state(scene: Scene) -> State:
    """Lay out fluid and wall particles for a scene; raise SceneError on a geometric problem."""
    dim, dx = scene.dim, scene.discretisation.dx
    x_f, v_f, m_f = _fluid_particles(scene)
    if scene.fluid.jitter > 0:
        rng = np.random.default_rng(scene.fluid.seed)
        x_f = x_f + rng.uniform(-1, 1, size=x_f.shape) * scene.fluid.jitter * dx
    lo, hi = np.array(scene.domain.lower), np.array(scene.domain.upper)
    outside = np.any((x_f < lo) | (x_f > hi), axis=1)
    if np.any(outside):
        k = int(np.argmax(outside))
        raise SceneError("fluid", f"{int(outside.sum())} fluid particles lie outside the domain "
                         f"(first at {x_f[k].tolist()}); domain is {lo.tolist()} to {hi.tolist()}")
    walls = scene.walls
    x_w = np.zeros((0, dim))
    if walls is not None:
        parts = [container_walls(scene)] if walls.container is not None else []
        parts += [lattice(b.lower, b.upper, dx) for b in walls.block]
        x_w = np.concatenate(parts) if parts else x_w
        if len(x_w) and len(x_f):
            gap, nearest = cKDTree(x_w).query(x_f)
            close = gap < 0.5 * dx * (1 - 1e-9)
            if np.any(close):
                k = int(np.argmax(close))
                raise SceneError("walls", f"{int(close.sum())} fluid particles overlap the walls (fluid "
                                 f"at {x_f[k].tolist()} is {gap[k]:.3g} m from a wall particle, < dx/2)")
    if m_f is None:
        m0 = rest_mass(scene) if scene.fluid.mass == "rest_density" else scene.fluid.rho0 * dx**dim
        m_f = np.full(len(x_f), m0)
        m_w = np.full(len(x_w), m0)
    else:
        m_w = np.full(len(x_w), scene.fluid.rho0 * dx**dim)
    x = np.concatenate([x_f, x_w])
    n = len(x)
    rho = initial_density(scene, x_f, x_w) if scene.discretisation.density == "continuity" else None
    return State(rho=rho, x=np.ascontiguousarray(x, dtype=np.float64),
                 v=np.concatenate([v_f, np.zeros_like(x_w)]).astype(np.float64),
                 m=np.concatenate([m_f, m_w]).astype(np.float64),
                 is_wall=np.concatenate([np.zeros(len(x_f), bool), np.ones(len(x_w), bool)]),
                 id=np.arange(n, dtype=np.int64))
