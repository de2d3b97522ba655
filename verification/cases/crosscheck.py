"""Engine cross-check on every shipped scene: the reference and the fast engine agree."""

from __future__ import annotations

import sph
from sph.core.budget import scene_work_terms
from sph.core.files import read_toml
from sph.core.scene import Scene
from sph.verification.case import SCENES, Check, Context, Outcome, markdown_table
from sph.verification.covering import pairwise
from sph.verification.crosscheck import RTOL_EVALUATION, RTOL_POSITIONS, crosscheck

NAME = "crosscheck"
TITLE = "Reference and fast engine agree on every shipped scene"
WHAT = ("On every shipped scene, and on two variants that run the lecture formulation with its Laplacian "
        "viscosity (one with the Gaussian kernel): one evaluation of density, pressure and acceleration by "
        "both engines on the initial state "
        "agrees to rtol 1e-10 (absolute tolerance 1e-10 times the field's magnitude, or its physical "
        "scale rho0, k, k/(rho0 h) where the field is zero up to round-off); after 50 steps of each engine "
        "the positions, matched by particle id, agree to 1e-8 of the domain size. The engines share no "
        "physics code, so this is an independent check of both. The quick profile takes lecture_3d at "
        "dx = 0.05 m (0.4 m deep, periodic), the others at their own dx. The remedies (density method, "
        "density diffusion, kernel correction, damped start, particle shifting) are swept pairwise with the wall model and the integrator on the "
        "dam break (a covering design: every two choices meet in some row), with d rho/dt in the evaluation "
        "and the evolved density after 50 steps to 1e-8 of rho0; with particle shifting the shift of one step is compared "
        "in the evaluation (a jittered Taylor-Green lattice moves every particle). Where a scene has terms that do not "
        "conserve energy, the work the energy budget booked for each after 50 steps agrees to 1e-8 of the larger of "
        "that work and the kinetic energy.")


# The shipped physical scenes use the monaghan formulation; these variants put the lecture's own
# terms (pressure averaging, Laplacian viscosity with lapW, the normalised Gaussian) through both
# engines too, so that a slip in either engine's lecture terms is caught here; the lecture's vortex
# runs the lecture's method (the shipped scene's remedies unset: a None value removes the key).
VARIANTS = {
    "hydrostatic_2d_lecture_laplacian": ("hydrostatic_2d.toml", {
        "discretisation.formulation": "lecture", "effects.viscosity": {"model": "laplacian", "mu": 1.0}}),
    "taylor_green_2d_gaussian_lecture": ("taylor_green_2d.toml", {
        "discretisation.kernel": "gaussian", "discretisation.h_over_dx": 1.3,
        "discretisation.formulation": "lecture", "effects.viscosity.model": "laplacian",
        "discretisation.density": None, "effects.density_diffusion": None, "effects.particle_shifting": None}),
    # particle shifting where it moves every particle: a jittered lattice in a periodic box
    "taylor_green_2d_jittered_shifting": ("taylor_green_2d.toml", {
        "fluid.jitter": 0.1, "effects.particle_shifting": {"model": "sun2017"}}),
}


# The quick profile cross-checks these shipped scenes at a coarser dx: the reference engine is O(N^2),
# and the engines' agreement does not depend on the resolution. lecture_3d's periodic depth must hold
# two kernel supports, so it is made 0.4 m deep at dx = 0.05 (3 150 particles instead of 6 592).
QUICK = {
    "lecture_3d": {"discretisation.dx": "0.05", "domain.upper": "[1.25, 1.0, 0.4]",
                   "fluid.block[0].upper": "[0.25, 0.5, 0.4]", "walls.container.upper": "[1.0, 0.75, 0.4]"},
}


# The remedy flags and the choices they interact with, swept pairwise on the dam break (moving fluid,
# gravity, walls) rather than as a full product; a row the scene validation refuses is not drawn.
REMEDY_FACTORS = {
    "discretisation.density": ("summation", "continuity"),
    "effects.density_diffusion": (None, "molteni", "fourtakas", "antuono"),
    "effects.kernel_correction": (None, "bonet_lok"),
    "effects.damped_start": (None, "gravity_ramp", "velocity"),
    "effects.particle_shifting": (None, "sun2017"),
    "walls.model": ("dummy", "adami"),
    "time.integrator": ("symplectic_euler", "leapfrog", "explicit_euler"),
}
REMEDY_BASE = "dam_break_2d.toml"
REMEDY_DX = {True: "0.125", False: "0.0625"}  # quick: a/dx = 8 (318 particles), else the shipped dx


def remedy_allowed(row: dict) -> bool:
    """Diffusion acts on the continuity equation's density only (as the scene validation says)."""
    return row["effects.density_diffusion"] is None or row["discretisation.density"] == "continuity"


def remedy_rows() -> list[dict]:
    return pairwise(REMEDY_FACTORS, remedy_allowed)


def remedy_scene(row: dict, quick: bool = False) -> Scene:
    """The dam break with one row of the remedy sweep (a gravity ramp of 50 steps' time, so that the
    cross-check's steps go through it and past it)."""
    overrides = {"discretisation.dx": REMEDY_DX[quick]}
    shipped = read_toml(SCENES / REMEDY_BASE, "scene file")
    for key, level in row.items():
        if level is None:
            if has_key(shipped, key):
                overrides[key] = None  # off, although the shipped scene has it
        elif key == "effects.density_diffusion":
            overrides[key] = f'{{model="{level}", delta=0.1}}'
        elif key in ("effects.kernel_correction", "effects.particle_shifting"):
            overrides[key] = f'{{model="{level}"}}'
        elif key == "effects.damped_start":
            rate = ", rate=50.0" if level == "velocity" else ""
            overrides[key] = f'{{model="{level}", duration=0.01{rate}}}'
        else:
            overrides[key] = f'"{level}"'
    return sph.load_scene(SCENES / REMEDY_BASE, overrides)


def has_key(table: dict, key: str) -> bool:
    """Whether the dotted ``key`` is set in a scene table."""
    for part in key.split("."):
        if not isinstance(table, dict) or part not in table:
            return False
        table = table[part]
    return True


def remedy_name(row: dict) -> str:
    short = [str(level) for level in row.values() if level is not None]
    return "dam_break_2d+" + "+".join(short)


def _cases(quick: bool = False):
    """(name, scene) for every shipped scene (in the quick profile, QUICK's at a coarser dx) and every
    variant (a shipped scene with keys replaced)."""
    for path in sorted(SCENES.glob("*.toml")):
        yield path.stem, sph.load_scene(path, QUICK.get(path.stem) if quick else None)
    for name, (file, changes) in VARIANTS.items():
        table = read_toml(SCENES / file, "scene file")
        for key, value in changes.items():
            *sections, leaf = key.split(".")
            node = table
            for part in sections:
                node = node[part]
            if value is None:
                node.pop(leaf, None)
            else:
                node[leaf] = value
        yield name, sph.parse_scene(table)
    for row in remedy_rows():
        yield remedy_name(row), remedy_scene(row, quick)


def run(ctx: Context) -> Outcome:
    checks, rows, metrics = [], [], {}
    for name, scene in _cases(ctx.quick):
        r = crosscheck(scene)
        continuity = scene.discretisation.density == "continuity"
        shifting = scene.effects.particle_shifting is not None
        checks.append(Check(f"{name}_evaluation", r.evaluation, RTOL_EVALUATION,
                            note="max over rho, p, a" + (", d rho/dt" if continuity else "")
                            + (", the shift" if shifting else "")))
        checks.append(Check(f"{name}_positions_50_steps", r.positions, RTOL_POSITIONS))
        if continuity:
            checks.append(Check(f"{name}_density_50_steps", r.density, RTOL_POSITIONS, note="of rho0"))
        booked = bool(scene_work_terms(scene.effects, scene.walls is not None))
        if booked:
            checks.append(Check(f"{name}_work_50_steps", r.work, RTOL_POSITIONS,
                                note="the energy budget's work, of max(|W|, kinetic energy)"))
        rows.append([name, r.particles, r.rho, r.p, r.a, r.drho if continuity else "-",
                     r.shift if shifting else "-", r.positions, r.density if continuity else "-",
                     r.work if booked else "-"])
        metrics[name] = r.as_dict()
    table = markdown_table(["scene", "N", "rho", "p", "a", "d rho/dt", "shift", "positions after 50 steps",
                            "density after 50 steps", "work after 50 steps"], rows)
    return Outcome(checks=checks, table=table, metrics=metrics)
