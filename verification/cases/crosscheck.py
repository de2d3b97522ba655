"""Engine cross-check on every shipped scene: the reference and the fast engine agree."""

from __future__ import annotations


import sph
from sph.core.files import read_toml
from sph.verification.case import SCENES, Check, Context, Outcome, markdown_table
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
        "dx = 0.05 m (0.4 m deep, periodic), the others at their own dx.")


# The shipped physical scenes use the monaghan formulation; these variants put the lecture's own
# terms (pressure averaging, Laplacian viscosity with lapW, the normalised Gaussian) through both
# engines too, so that a slip in either engine's lecture terms is caught here.
VARIANTS = {
    "hydrostatic_2d_lecture_laplacian": ("hydrostatic_2d.toml", {
        "discretisation.formulation": "lecture", "effects.viscosity": {"model": "laplacian", "mu": 1.0}}),
    "taylor_green_2d_gaussian_lecture": ("taylor_green_2d.toml", {
        "discretisation.kernel": "gaussian", "discretisation.h_over_dx": 1.3,
        "discretisation.formulation": "lecture", "effects.viscosity.model": "laplacian"}),
}


# The quick profile cross-checks these shipped scenes at a coarser dx: the reference engine is O(N^2),
# and the engines' agreement does not depend on the resolution. lecture_3d's periodic depth must hold
# two kernel supports, so it is made 0.4 m deep at dx = 0.05 (3 150 particles instead of 6 592).
QUICK = {
    "lecture_3d": {"discretisation.dx": "0.05", "domain.upper": "[1.25, 1.0, 0.4]",
                   "fluid.block[0].upper": "[0.25, 0.5, 0.4]", "walls.container.upper": "[1.0, 0.75, 0.4]"},
}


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
            node[leaf] = value
        yield name, sph.parse_scene(table)


def run(ctx: Context) -> Outcome:
    checks, rows, metrics = [], [], {}
    for name, scene in _cases(ctx.quick):
        r = crosscheck(scene)
        worst = max(r.rho, r.p, r.a)
        checks.append(Check(f"{name}_evaluation", worst, RTOL_EVALUATION, note="max over rho, p, a"))
        checks.append(Check(f"{name}_positions_50_steps", r.positions, RTOL_POSITIONS))
        rows.append([name, r.particles, r.rho, r.p, r.a, r.positions])
        metrics[name] = r.as_dict()
    table = markdown_table(["scene", "N", "rho", "p", "a", "positions after 50 steps"], rows)
    return Outcome(checks=checks, table=table, metrics=metrics)
