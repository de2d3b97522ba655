"""The fast engine: the reference's physics on cell lists, O(N), parallel (docs/architecture.md).

Each force evaluation bins the particles into cells, sorts the state into cell order (the State
keeps every particle's ``id``, so outputs are compared by id), then runs the passes that
``sph.fast.passes`` compiles for the scene's ``Flags``: density, EOS, walls, forces. Only the effects
the scene names are compiled in; the numbers travel as one ``Params``.
"""

from __future__ import annotations

from dataclasses import replace
from typing import NamedTuple

import numpy as np
from numba import prange

from sph.core.budget import WorkBook, scene_work_terms
from sph.core.protocol import Evaluation
from sph.core.scene import Scene
from sph.core.state import State, ball_count, state_bytes
from sph.fast.budget import fluid_work, power_sums
from sph.fast.cells import cell_of, counting_sort, make_grid
from sph.fast.correction import row_width
from sph.fast.flags import ANTUONO, flags_for, params_for
from sph.fast.forces import gravity_ramp, row_columns, velocity_damping_rate
from sph.fast.integrate import INTEGRATORS, drift
from sph.fast.jit import loop
from sph.fast.neighbours import NeighbourList, build_list, max_displacement2, pairs_within
from sph.fast.passes import compile_passes
from sph.fast.shifting import SUMS

SKIN = 0.15  # neighbour-list skin as a fraction of the kernel support


def _pad3(values, fill=0.0) -> np.ndarray:
    out = np.full(3, fill, dtype=float)
    out[: len(values)] = values
    return out


@loop
def _gather_rows(src, order, dst):
    for k in prange(len(order)):
        for c in range(src.shape[1]):
            dst[k, c] = src[order[k], c]


def _permute(array: np.ndarray, order: np.ndarray) -> np.ndarray:
    """array[order], in parallel for the (N, d) arrays that dominate the cost."""
    if array.ndim == 2 and array.dtype == np.float64:
        out = np.empty_like(array)
        _gather_rows(array, order, out)
        return out
    return array[order]


class Fused(NamedTuple):
    """What the forces pass also took at its positions, for the step to reuse (None where not taken):
    the particle shift's sums (always, with shifting) and, for the Euler schemes, Antuono's rows (its
    density gradients with the densities and fluid volumes they were taken at, fast/correction.py) or
    Molteni's or Fourtakas's diffusion term D (Flags.diffusion_at_forces)."""
    shift_sums: np.ndarray | None
    rows: np.ndarray | None
    diffusion: np.ndarray | None


NOT_FUSED = Fused(None, None, None)


class FastEngine:
    """Numba cell-list engine; same interface as the reference: evaluate, step, interpolate."""

    name = "fast"

    def __init__(self, scene: Scene):
        self.scene = scene
        self.flags = flags_for(scene)
        self.passes = compile_passes(self.flags)
        self._row_width = row_columns(self.flags)[1]
        self.params = params_for(scene)
        self.support = scene.discretisation.support
        gravity = scene.effects.gravity
        self.g = _pad3(gravity.g if gravity else ())
        self.ramp = scene.effects.gravity_ramp  # the gravity ramp's duration T, or None
        self.damping = scene.effects.velocity_damping
        self.lower = np.array(scene.domain.lower, dtype=float)
        self.upper = np.array(scene.domain.upper, dtype=float)
        self.box = _pad3(np.where(scene.periodic, self.upper - self.lower, 0.0))
        self.integrator = INTEGRATORS[scene.time.integrator]
        self.skin = SKIN * self.support
        self._none = np.zeros((1, 3))  # an output array a scene without the effect never writes
        self._fused = NOT_FUSED  # what the latest acceleration's forces pass also took (used once)
        self._fused_list = -1    # the neighbour list (its rebuild count) those were taken over
        self.book = WorkBook(scene_work_terms(scene.effects, scene.walls is not None))  # the energy budget (sph/core/budget.py)
        self._cache: dict | None = None
        self._rows: np.ndarray | None = None  # the forces pass's packed rows (_packed_rows)
        self.rebuilds = 0
        self.last_rho: np.ndarray | None = None  # density of the latest acceleration, in state order

    def check_size(self, n: int) -> None:
        """The fast engine takes any N that fits in memory (the preflight checks that)."""

    def memory_bytes(self, n: int) -> int:
        """The state, the neighbour list (4 bytes an entry within support + skin, counted and then
        filled), its offsets, upper starts, counts (and those below), highest neighbours, cells and the
        positions it was built at, and the forces pass's packed rows."""
        d = self.scene.dim
        entries = n * ball_count(d, self.support + self.skin, self.scene.discretisation.dx)
        return int(state_bytes(n, d) + 4 * entries + n * 8 * (6 + d + self._row_width))

    # -- cells and neighbour lists -------------------------------------------------------------
    def _sort(self, state: State, reach: float):
        """Sort the state into cell order (cells of edge >= reach) in place.

        Returns each particle's cell, the cell starts and the grid."""
        grid = make_grid(state.x, reach, self.scene.periodic, self.lower, self.upper)
        cells = np.empty(state.n, dtype=np.int64)
        cell_of(state.x, grid.lower, grid.edge, grid.count, cells)
        order, start = counting_sort(cells, grid.cells)
        state.permuted(order, _permute)
        return cells[order], start, grid

    def _build(self, state: State) -> NeighbourList:
        """Sort the state and list every pair within support + skin."""
        reach = self.support + self.skin
        cells, start, grid = self._sort(state, reach)
        return build_list(state.x, cells, start, grid, reach, self.scene.dim, self.flags.periodic)

    def _list_holds(self, state: State) -> bool:
        """Does the cached list hold for this state: same particles in the same order, none moved
        more than skin/2 since it was built?"""
        cache = self._cache
        return (cache is not None and cache["n"] == state.n and np.array_equal(cache["id"], state.id)
                and max_displacement2(state.x, cache["x"], self.box) < (0.5 * self.skin) ** 2)

    def _neighbours(self, state: State) -> NeighbourList:
        """The cached list if it still holds for this state, else a new one (which re-sorts the state)."""
        if self._list_holds(state):
            return self._cache["list"]
        lst = self._build(state)
        self._cache = {"n": state.n, "id": state.id.copy(), "x": state.x.copy(), "list": lst}
        self.rebuilds += 1
        return lst

    def checkpoint_data(self) -> dict[str, np.ndarray]:
        """The positions the current neighbour list was built at (the list follows from them)."""
        return {} if self._cache is None else {"list_x": self._cache["x"]}

    def restore(self, state: State, data: dict[str, np.ndarray]) -> None:
        """Rebuild the checkpoint's neighbour list, so that a resumed run sums pairs in the same
        order as the uninterrupted one. The list's positions are already in cell order, so the
        (stable) cell sort of the rebuild leaves the order as it was."""
        self._fused = NOT_FUSED  # taken over another list, if any
        if "list_x" not in data:
            self._cache = None
            return
        work = replace(state.copy(), x=data["list_x"].copy(), a=None)
        lst = self._build(work)
        if not np.array_equal(work.id, state.id):
            raise ValueError("checkpoint: the neighbour list does not match the particle order")
        self._cache = {"n": state.n, "id": state.id.copy(), "x": data["list_x"].copy(), "list": lst}

    # -- steps 1-3 ------------------------------------------------------------------------------
    def _gravity(self, t: float) -> np.ndarray:
        """g at time t, as the gravity ramp of the damped start holds it back (the passes' (3,) g)."""
        return gravity_ramp(t, self.ramp) * self.g

    def _rates(self, state: State, lst: NeighbourList, with_rate: bool = False,
               summation: np.ndarray | None = None):
        """rho, p, a, (with_rate and continuity density) d rho/dt, the (power, drift) sums of the shares of
        a that the energy budget books (the viscosity's, the walls', by name; the forces pass sums them) and
        what the forces pass also took (``Fused``: the particle shift's sums, the density diffusion's part),
        of the (cell-sorted) state over the neighbour list.
        With summation density, ``summation`` (if given) gets the density pass's rho before the wall
        model sets the walls' own."""
        passes, params, flags = self.passes, self.params, self.flags
        n, dim = state.x.shape
        g = self._gravity(state.t)
        rho, p, v = self._densities(state, lst, g, summation)
        offsets, neighbours = lst.offsets, lst.neighbours
        V, packed = np.empty(n), self._packed_rows(n)
        passes.per_particle(state.x, v, state.m, rho, p, state.is_wall, V, packed)
        a = np.empty((n, dim))
        if flags.damping:
            params = params._replace(zeta=velocity_damping_rate(state.t, self.damping.rate, self.damping.duration))
        shift_sums = np.empty((n, SUMS)) if flags.shifting else self._none
        rows = np.empty((n, row_width(dim))) if flags.gradient_at_forces else None  # Antuono's
        diffusion = np.empty(n) if flags.term_at_forces else None
        visc_power, visc_drift, wall_power, wall_drift = passes.forces(
                      packed, offsets, neighbours, self.box, g, params, a, shift_sums,
                      rows if rows is not None else self._none,
                      diffusion if diffusion is not None else self._none[0])
        fused = Fused(shift_sums if flags.shifting else None, rows, diffusion)
        drho = (self._density_rate(state, lst, rho, V, g, fused)[0]
                if with_rate and flags.continuity else None)
        powers = {}  # the energy budget's (power, drift) of the viscosity's and the walls' shares of a
        if flags.viscosity:
            powers["viscosity"] = (visc_power, visc_drift)
        if flags.walls:
            powers["walls"] = (wall_power, wall_drift)
        return rho, p, a, drho, powers, fused

    def _packed_rows(self, n: int) -> np.ndarray:
        """The forces pass's packed rows (fast/forces.py: row_columns), one array kept from evaluation to
        evaluation: at N = 1e6 a new one (64 MB in 2-D) is fresh memory from the system each time, and
        touching its pages had made the per-particle pass 26 ns of a 157 ns particle-step."""
        if self._rows is None or len(self._rows) != n:
            self._rows = np.empty((n, self._row_width))
        return self._rows

    def _densities(self, state: State, lst: NeighbourList, g: np.ndarray, summation: np.ndarray | None = None):
        """Steps 1-2 of ``_rates``: rho (the state's with continuity density), p and the velocities the
        wall model gives the wall particles (their rho and p too); ``summation`` as in ``_rates``."""
        passes, params, flags, n = self.passes, self.params, self.flags, state.n
        if flags.continuity:
            rho = state.rho.copy()
        else:
            rho = np.empty(n)
            self._density(state, lst, rho)
            if summation is not None:
                np.copyto(summation, rho)
        p = np.zeros(n)
        if flags.pressure:
            passes.pressure(rho, params, p)
        v = state.v
        if flags.adami:
            v = state.v.copy()
            passes.walls(state.x, state.v, rho, p, state.is_wall, lst.offsets, lst.neighbours, self.box, g, params, v)
        return rho, p, v

    def _density(self, state: State, lst: NeighbourList, rho: np.ndarray) -> None:
        """Lecture step 1 into ``rho``: the density pass over the list (fast/density.py)."""
        self.passes.density(state.x, state.m, lst.offsets, lst.upper, lst.neighbours, lst.chunks, self.box,
                            self.params, rho)

    def _density_rate(self, state: State, lst: NeighbourList, rho, V, g,
                      fused: Fused = NOT_FUSED) -> tuple[np.ndarray, np.ndarray | None, float]:
        """d rho/dt and, with density diffusion, its diffusion term D alone and D's power (the energy
        budget's sum_i m_i (p_i / rho_i^2) D_i, which the continuity pass sums). What the forces pass took
        at these positions and densities (``fused``: Antuono's rows, or D itself) is used; else the
        continuity pass takes D, and Antuono's rows come from the gradient's own pass."""
        flags, offsets, neighbours = self.flags, lst.offsets, lst.neighbours
        if flags.diffusion_at_forces and fused.rows is None and fused.diffusion is None:
            raise RuntimeError("fast engine: the density rate needs the density diffusion's part that the forces "
                               "pass at these positions takes, and none was taken over this list")
        drho = np.empty(state.n)
        D = fused.diffusion if flags.term_at_forces else (np.empty(state.n) if flags.diffusion else self._none[0])
        rows = self._none  # Antuono's rows (fast/correction.py)
        if flags.gradient_at_forces:
            rows = fused.rows
        elif flags.diffusion == ANTUONO:  # the renormalised gradients over the fluid neighbours, by their pass
            rows = np.empty((state.n, row_width(state.dim)))
            self.passes.density_gradient(state.x, V, rho, state.is_wall, offsets, neighbours, self.box, self.params,
                                         rows)
        power = self.passes.continuity(state.x, state.v, state.m, rho, V, state.is_wall, offsets, lst.upper,
                                       neighbours, lst.chunks, self.box, g, self.params, rows, drho, D)
        return drho, (D if self.flags.diffusion else None), power

    def acceleration(self, state: State) -> np.ndarray:
        """Steps 1-3; may sort the state into cell order first (the caller re-reads its arrays). The
        energy budget is given the shares of the viscosity and of the damped start. With shifting the
        shift's sums at these positions are kept for ``step`` (the step's last evaluation gives them),
        with diffusion_at_forces the diffusion's part for the ``density_rate`` that follows at these positions."""
        rho, _, a, _, powers, self._fused = self._rates(state, self._neighbours(state))
        self._fused_list = self.rebuilds
        self.last_rho = rho  # for the run driver's watchdog
        self.book.forces(self._power_sums(state, a, powers))
        return a

    def _power_sums(self, state: State, a: np.ndarray,
                    powers: dict[str, tuple[float, float]]) -> dict[str, tuple[float, float]]:
        """(sum m a_k . v, sum m a_k . a) over the fluid for the terms whose work the budget books: the
        forces pass's (viscosity, walls), and the damped start's, -zeta(t) v_i plus the gravity the ramp
        holds back, (f(t) - 1) g (fast/budget.py's loop, without building a_k)."""
        out = dict(powers)
        if self.scene.effects.damped_start is not None:
            zeta = velocity_damping_rate(state.t, self.damping.rate, self.damping.duration) if self.damping else 0.0
            vv, va = power_sums(state.m, state.is_wall, state.v, state.v, a)
            power, drift = -zeta * vv, -zeta * va
            held_back = (gravity_ramp(state.t, self.ramp) - 1.0) * self.g
            if np.any(held_back):
                power += fluid_work(state.m, state.is_wall, state.v, held_back)
                drift += fluid_work(state.m, state.is_wall, a, held_back)
            out["damped_start"] = (power, drift)
        return out

    def _take_fused(self, name: str) -> np.ndarray | None:
        """One of the latest forces pass's by-products (a field of ``Fused``), once, and only while the
        list (and so the particles' order) is the one it was taken over; else None."""
        value = getattr(self._fused, name)
        self._fused = self._fused._replace(**{name: None})
        return value if self._fused_list == self.rebuilds else None

    def density_rate(self, state: State) -> np.ndarray:
        """d rho/dt of the continuity equation at the state as it is (the integrators call it with the
        updated velocity); may sort the state first, like ``acceleration``. With density diffusion the
        energy budget is given its power sum_i m_i (p_i / rho_i^2) D_i."""
        lst = self._neighbours(state)
        fused = NOT_FUSED._replace(rows=self._take_fused("rows"), diffusion=self._take_fused("diffusion"))
        # V_j only where the continuity pass or the gradient's pass takes the diffusion itself (leapfrog)
        taken = fused.rows is not None or fused.diffusion is not None
        V = state.m / state.rho if self.flags.diffusion and not taken else self._none[0]
        drho, D, power = self._density_rate(state, lst, state.rho, V, self._gravity(state.t), fused)
        if D is not None:
            self.book.density_rate(power)
        return drho

    def evaluate(self, state: State) -> Evaluation:
        """Steps 1-3 at the state, returned in the state's own particle order. The state is unchanged:
        the run's own state is evaluated over the list its steps use while it holds (an output then
        builds no list), any other over a new list of a sorted copy."""
        work, lst, back = self._listed(state)
        fill = np.empty(state.n)  # sum_j m_j W_ij / rho0, self included: the density pass
        rho, p, a, drho, _, _ = self._rates(work, lst, with_rate=True, summation=fill)
        out = Evaluation(rho=np.empty(state.n), p=np.empty(state.n), a=np.empty_like(state.x),
                         pairs=pairs_within(work.x, lst, self.box, self.support, self.scene.dim, self.flags.periodic))
        out.rho[back], out.p[back], out.a[back] = rho, p, a
        out.fill = self._fill(work, lst, fill, back)
        if drho is not None:
            out.drho = np.empty(state.n)
            out.drho[back] = drho
        return out

    def densities(self, state: State) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """rho, p and fill of ``evaluate`` without its forces pass and pair count: what an output's
        diagnostics read (the same passes, so the same numbers)."""
        work, lst, back = self._listed(state)
        fill = np.empty(state.n)
        rho, p, _ = self._densities(work, lst, self._gravity(work.t), fill)
        out_rho, out_p = np.empty(state.n), np.empty(state.n)
        out_rho[back], out_p[back] = rho, p
        return out_rho, out_p, self._fill(work, lst, fill, back)

    def _listed(self, state: State):
        """The state to evaluate over a list, the list, and where its particles sit in ``state``: the
        state itself over its cached list while that holds, else a sorted copy over a new list."""
        if self._list_holds(state):
            return state, self._cache["list"], slice(None)
        work = state.copy()
        lst = self._build(work)
        return work, lst, self._back(state, work)

    def _fill(self, work: State, lst: NeighbourList, summation: np.ndarray, back) -> np.ndarray:
        """The kernel completeness S_i = sum_j m_j W_ij / rho0 in ``state``'s order: the density pass's sum
        (``summation``), or with continuity density a density pass of its own (the evolved density is
        not the sum)."""
        if self.flags.continuity:
            self._density(work, lst, summation)
        out = np.empty(work.n)
        out[back] = summation / self.scene.fluid.rho0
        return out

    def shift(self, state: State, dt: float) -> np.ndarray:
        """The displacement dr_i the scene's particle shifting gives each particle after a step of dt at
        this state, in the state's own order (the state is unchanged); zeros without shifting."""
        if not self.flags.shifting:
            return np.zeros_like(state.x)
        work = state.copy()
        dr = self._shift(work, dt, self._sums(work, self._build(work)))
        out = np.empty_like(dr)
        out[self._back(state, work)] = dr
        return out

    def _sums(self, state: State, lst: NeighbourList) -> np.ndarray:
        """The shift's sums of the (cell-sorted) state over the neighbour list, by their own pass."""
        sums = np.empty((state.n, SUMS))
        self.passes.shift_sums(state.x, state.m, state.is_wall, lst.offsets, lst.neighbours, self.box, self.params,
                               sums)
        return sums

    def _shift(self, state: State, dt: float, sums: np.ndarray) -> np.ndarray:
        """dr of the state from the shift's sums at its positions (fast/shifting.py)."""
        disc = self.scene.discretisation
        U = self.passes.max_fluid_speed(state.v, state.is_wall)  # state.max_fluid_speed, compiled
        scale = self.scene.effects.particle_shifting.coefficient * disc.h * U * dt
        dr = np.empty_like(state.x)
        self.passes.displacement(sums, state.is_wall, scale, dr)
        return dr

    @staticmethod
    def _back(state: State, work: State) -> np.ndarray:
        """Where each particle of the sorted copy ``work`` sits in ``state`` (by id)."""
        by_id = np.argsort(state.id)
        return by_id[np.searchsorted(state.id[by_id], work.id)]

    # -- steps 4-5 ------------------------------------------------------------------------------
    def step(self, state: State, dt: float) -> None:
        """Steps 4-5 with the scene's integrator, then the scene's particle shifting (not the lecture's),
        from the sums of the step's last force evaluation (at x^(n+1) with leapfrog, x^n with the Euler
        schemes; docs/physics.md, particle shifting)."""
        self.integrator(state, dt, self.acceleration, self.density_rate if self.flags.continuity else None,
                        self.lower, self.box, self.book)
        if self.flags.shifting:
            sums = self._take_fused("shift_sums")
            if sums is None:  # each integrator evaluates the forces over the list it ends the step on
                raise RuntimeError(f"fast engine: the integrator {self.scene.time.integrator!r} left no forces "
                                   "pass over the step's list for the particle shift")
            dr = self._shift(state, dt, sums)
            if self.flags.gravity:  # the shift's work: the potential energy it moves, -sum_i m_i dr_i . g
                self.book.shifted(-fluid_work(state.m, state.is_wall, dr, self.g))
            drift(state.x, dr, state.is_wall, 1.0, self.lower, self.box)  # x_i += dr_i, wrapped
        state.t += dt
        state.step += 1

    # -- step 6 ---------------------------------------------------------------------------------
    def interpolate(self, state: State, points: np.ndarray, shepard: bool = True) -> dict[str, np.ndarray]:
        """Velocity, density and pressure at ``points`` from the fluid particles (cell list)."""
        work = state.copy()
        cells, start, grid = self._sort(work, self.support)
        lst = build_list(work.x, cells, start, grid, self.support, state.dim, self.flags.periodic)
        rho, p, _ = self._densities(work, lst, self._gravity(work.t))
        dim = state.dim
        V = np.where(work.is_wall, 0.0, work.m / rho)
        values = np.ascontiguousarray(np.column_stack([work.v, rho, p]))
        out = np.empty((len(points), values.shape[1] + 1))
        self.passes.interpolate(np.ascontiguousarray(points, dtype=float), work.x, V, values, grid.lower,
                                grid.edge, grid.count, start, grid.periodic, self.box, self.params, out, shepard)
        return {"velocity": out[:, :dim], "density": out[:, dim], "pressure": out[:, dim + 1],
                "shepard": out[:, dim + 2]}
