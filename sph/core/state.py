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
from sph.core.registry import KERNELS
from sph.core.scene import AXES, Block, Scene, SceneError


@dataclass
class State:
    """Positions x (N, d), velocities v (N, d), masses m (N,), the wall flag, ids and the clock.

    ``a`` is the acceleration of the last force evaluation; the leapfrog integrator reuses it
    (kick-drift-kick with one evaluation per step), so it is part of the state for checkpoints.
    """
    x: np.ndarray
    v: np.ndarray
    m: np.ndarray
    is_wall: np.ndarray
    id: np.ndarray
    t: float = 0.0
    step: int = 0
    a: np.ndarray | None = field(default=None, repr=False)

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

    def copy_into(self, other: "State | None") -> "State":
        """A copy of this state, reusing ``other``'s arrays where the shapes allow (no allocation
        on the hot path: the run driver keeps the last good state every step)."""
        if other is None or other.x.shape != self.x.shape or (other.a is None) != (self.a is None):
            return self.copy()
        for name in ("x", "v", "m", "is_wall", "id") + (("a",) if self.a is not None else ()):
            np.copyto(getattr(other, name), getattr(self, name))
        other.t, other.step = self.t, self.step
        return other

    def copy(self) -> "State":
        return replace(self, x=self.x.copy(), v=self.v.copy(), m=self.m.copy(),
                       is_wall=self.is_wall.copy(), id=self.id.copy(),
                       a=None if self.a is None else self.a.copy())


def lattice(lower: tuple[float, ...], upper: tuple[float, ...], dx: float) -> np.ndarray:
    """Cell-centred lattice points lower + (i + 1/2) dx filling the box [lower, upper]."""
    axes = []
    for lo, hi in zip(lower, upper):
        count = max(1, int(round((hi - lo) / dx)))
        axes.append(lo + (np.arange(count) + 0.5) * dx)
    mesh = np.meshgrid(*axes, indexing="ij")
    return np.stack([c.ravel() for c in mesh], axis=1)


def rest_mass(scene: Scene) -> float:
    """Particle mass that makes summation density exactly rho0 on an undisturbed lattice.

    The lecture leaves masses open; m = rho0 dx^d ("volume") gives rho0 times the kernel's lattice
    sum sum_j dx^d W_ij (1.0105 for Wendland C2 at h/dx = 1.3 in 2-D), a 7 % stiffness offset in the
    Tait pressure. Dividing by the lattice sum removes that offset, so a lattice at rest has p = 0.
    """
    disc = scene.discretisation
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


def container_walls(scene: Scene) -> np.ndarray:
    """Wall particles in `layers` lattice layers outside each closed, non-periodic container face."""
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
    points = lattice(tuple(lower), tuple(upper), dx)
    within = (points > np.array(c.lower)) & (points < np.array(c.upper))
    within[:, list(scene.periodic)] = True  # a periodic axis has no faces
    inside = np.all(within, axis=1)
    return points[~inside]


def hydrostatic_compression(scene: Scene, block: Block, x: np.ndarray) -> np.ndarray:
    """Move lattice points along gravity so that the column starts in Tait hydrostatic balance.

    The mass per area above a point at lattice depth s = H0 - y0 is rho0 s, so p = rho0 g s exactly,
    and rho = rho0 (1 + (p - p_b)/k)^(1/gamma) (docs/physics.md). Each layer is thinned by rho0 / rho:
    y = integral_0^y0 rho0/rho dy0' = [u(0)^(1-1/gamma) - u(y0)^(1-1/gamma)] / (a (1 - 1/gamma)),
    u(y0) = 1 + a (H0 - y0), a = rho0 g / k, measured from the block's bottom against gravity.
    """
    g = np.asarray(scene.effects.gravity.g, dtype=float)
    axis = int(np.flatnonzero(g)[0])
    sign = -np.sign(g[axis])  # "up" is against gravity
    gamma = scene.effects.pressure.gamma
    a = scene.fluid.rho0 * abs(g[axis]) / scene.k
    bottom, top = (block.lower[axis], block.upper[axis]) if sign > 0 else (block.upper[axis], block.lower[axis])
    height = sign * (x[:, axis] - bottom)  # y0 above the bottom
    total = abs(top - bottom)
    e = 1.0 - 1.0 / gamma
    u = lambda y0: 1.0 + a * (total - y0)  # noqa: E731
    compressed = (u(0.0) ** e - u(height) ** e) / (a * e)
    out = x.copy()
    out[:, axis] = bottom + sign * compressed
    return out


def read_particles(scene: Scene) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """x, v, m from the scene's fluid.particles .npz (relative to the scene file), all checked."""
    name = scene.fluid.particles
    path = Path(scene.source).parent / name if scene.source else Path(name)
    where = "fluid.particles"
    try:
        data = np.load(path, allow_pickle=False)
    except (OSError, ValueError) as e:
        raise SceneError(where, f"cannot read {path}: {e}") from None
    if not isinstance(data, np.lib.npyio.NpzFile):
        raise SceneError(where, f"{path} is not an .npz archive with arrays x, v, m")
    with data:
        missing = [k for k in ("x", "v", "m") if k not in data.files]
        if missing:
            raise SceneError(where, f"{path} has no array {', '.join(missing)} (it has {', '.join(data.files)})")
        try:
            x, v, m = (np.asarray(data[k], dtype=float) for k in ("x", "v", "m"))
        except (TypeError, ValueError) as e:
            raise SceneError(where, f"{path}: x, v, m must be numeric arrays ({e})") from None
    if m.shape == (0,):
        raise SceneError(where, f"{path} holds no particles")
    if x.ndim != 2 or x.shape[1] != scene.dim or v.shape != x.shape or m.shape != (len(x),):
        raise SceneError(where, f"{path}: need x, v of shape (N, {scene.dim}) and m of (N,); got x "
                         f"{x.shape}, v {v.shape}, m {m.shape}")
    for key, values in (("x", x), ("v", v)):
        if not np.all(np.isfinite(values)):
            raise SceneError(where, f"{path}: {key} must be finite")
    bad = ~(np.isfinite(m) & (m > 0))
    if np.any(bad):
        k = int(np.argmax(bad))
        raise SceneError(where, f"{path}: every mass m must be finite and > 0; {int(bad.sum())} are "
                         f"not (m[{k}] = {float(m[k])!r})")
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
    return State(x=np.ascontiguousarray(x, dtype=np.float64),
                 v=np.concatenate([v_f, np.zeros_like(x_w)]).astype(np.float64),
                 m=np.concatenate([m_f, m_w]).astype(np.float64),
                 is_wall=np.concatenate([np.zeros(len(x_f), bool), np.ones(len(x_w), bool)]),
                 id=np.arange(n, dtype=np.int64))
