"""The ``sph`` command: a thin layer over the Python API (``sph.load_scene``, ``sph.simulate``)."""

from __future__ import annotations

import argparse
import os
import sys

from sph.core.protocol import RunDiverged, RunInterrupted
from sph.core.scene import load_scene
from sph.core.schema import SceneError
from sph.driver import options
from sph.driver.animate import add_parser as add_animate_parser
from sph.driver.engines import ENGINES
from sph.driver.run import resume, simulate
from sph.explain import add_parser as add_explain_parser
from sph.verification.bench import bench
from sph.verification.converge import add_parser as add_converge_parser
from sph.verification.cost import add_parser as add_cost_parser
from sph.verification.crosscheck import RTOL_EVALUATION, RTOL_POSITIONS, crosscheck
from sph.verification.verify import verify

EXIT_BAD_INPUT = 2
EXIT_DIVERGED = 3
EXIT_INTERRUPTED = 130  # as the shell reports a Ctrl-C


def cmd_run(args: argparse.Namespace) -> int:
    if args.resume is not None:
        if args.scene is not None or args.set or args.unset or args.allow_unstable_dt or args.allow_large:
            raise SceneError("--resume", "continues a run as it was: give only the run folder "
                             "(and optionally --t-end to extend it)")
        result = resume(args.resume, t_end=args.t_end, progress=not args.quiet)
    else:
        if args.scene is None:
            raise SceneError("", "give a scene file, or --resume RUN_DIR")
        overrides = options.overrides(args)
        if args.t_end is not None:  # validated like the file, and reported as the t_end used
            overrides["scene.t_end"] = repr(args.t_end)
        if args.allow_unstable_dt:
            overrides["time.allow_unstable_dt"] = "true"
        scene = load_scene(args.scene, overrides)
        result = simulate(scene, engine=args.engine, out=args.out, progress=not args.quiet,
                          allow_large=args.allow_large)
    s, scene = result.summary, result.scene
    print(f"{scene.scene.name}: {s['steps']} steps, {s['particles']} particles, "
          f"{s['wall_time_s']:.1f} s on the {result.engine} engine")
    if "hydrostatic" in s:
        h = s["hydrostatic"]
        print(f"bottom pressure {h['bottom_pressure']:.6g} Pa = {h['bottom_pressure_ratio']:.4f} x rho0 g H (second-half average)")
    print(f"report: {result.folder / 'report.md'}")
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    sizes = tuple(args.sizes) if args.sizes else None
    results = bench(dim=args.dim, sizes=sizes, threads=args.threads, steps=args.steps, out=args.out,
                    reference=not args.no_reference, repeat=args.repeat, remedies_only=args.remedies,
                    against=args.against, update_baseline=args.update_baseline)
    return 1 if results.get("slower") else 0


def cmd_crosscheck(args: argparse.Namespace) -> int:
    failed = 0
    for path in args.scenes:
        args.scene = path
        r = crosscheck(load_scene(path, options.overrides(args)), steps=args.steps)
        failed += not r.passed
        print(f"{'PASS' if r.passed else 'FAIL'} {path}: N = {r.particles}; evaluation rho {r.rho:.1e}, "
              f"p {r.p:.1e}, a {r.a:.1e} (bound {RTOL_EVALUATION:g}); positions after {r.steps} steps "
              f"{r.positions:.1e} (bound {RTOL_POSITIONS:g})")
    return 1 if failed else 0


def cmd_verify(args: argparse.Namespace) -> int:
    profile = "quick" if args.quick else "full" if args.full else "default"
    status, _ = verify(profile, tuple(args.case) if args.case else None, out=args.out,
                       update_baselines=args.update_baselines)
    return status


def parser() -> argparse.ArgumentParser:
    ap = options.Parser(prog="sph", description="Weakly compressible SPH: reference and fast engines, "
                                 "verification and reports.")
    sub = ap.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="simulate a scene and write a run folder")
    run.add_argument("scene", nargs="?", help="a scene file (TOML), e.g. scenes/dam_break_2d.toml")
    run.add_argument("--resume", metavar="RUN_DIR", default=None,
                     help="continue the run in RUN_DIR from its checkpoint (bit-identical to an unbroken run)")
    run.add_argument("--engine", choices=ENGINES, default="fast",
                     help="fast (Numba cell lists, default) or reference (readable O(N^2) NumPy)")
    run.add_argument("--t-end", type=float, default=None, help="override scene.t_end [s]")
    run.add_argument("--out", default="reports", help="parent folder of the run folder (default: reports)")
    options.add_overrides(run)
    run.add_argument("--allow-unstable-dt", action="store_true", help="accept a fixed dt above the stability bound")
    run.add_argument("--allow-large", action="store_true",
                     help="go past the preflight's memory and step limits (a run that may not fit or end)")
    run.add_argument("--quiet", action="store_true", help="no progress bar")
    run.set_defaults(func=cmd_run)

    bench = sub.add_parser("bench", help="time both engines on the dam break at growing N")
    bench.add_argument("--dim", type=int, choices=(2, 3), default=2)
    bench.add_argument("--sizes", type=options.real(99.5, 1e9), nargs="+", metavar="N",
                       help="particle counts (default 2-D: 1e4 3e4 1e5 3e5 1e6; 3-D: 1e4 3e4 1e5 3e5)")
    bench.add_argument("--threads", type=options.threads, default=None, help="Numba threads (default: all cores)")
    bench.add_argument("--steps", type=options.steps, default=10, help="warm steps timed per size (median)")
    bench.add_argument("--no-reference", action="store_true", help="skip the reference engine")
    bench.add_argument("--remedies", action="store_true",
                       help="only each remedy's cost over the plain step and where it goes (at one --sizes N, default 1e5)")
    bench.add_argument("--repeat", type=options.whole(1, 20), default=1,
                       help="runs per size, in fresh processes: their spread is each figure's noise (default 1)")
    bench.add_argument("--against", metavar="FILE", default=None,
                       help="compare with a baseline, e.g. verification/bench_baseline.json; exit 1 if a figure "
                            "got slower by more than its noise")
    bench.add_argument("--update-baseline", action="store_true",
                       help="write these figures to verification/bench_baseline.json (use --repeat 3 or more)")
    bench.add_argument("--out", default="reports", help="parent folder of the run folder")
    bench.set_defaults(func=cmd_bench)

    ver = sub.add_parser("verify", help="run the verification cases and write one report")
    level = ver.add_mutually_exclusive_group()
    level.add_argument("--quick", action="store_true", help="small versions of every case (CI, about 4 min)")
    level.add_argument("--full", action="store_true", help="the heaviest versions (and the studies)")
    ver.add_argument("--case", action="append", metavar="NAME", help="run only this case (repeatable)")
    ver.add_argument("--update-baselines", action="store_true",
                     help="rewrite verification/baselines.toml for this profile (review the diff)")
    ver.add_argument("--out", default="reports", help="parent folder of the report folder")
    ver.set_defaults(func=cmd_verify)

    cross = sub.add_parser("crosscheck", help="reference and fast engine on the same scene must agree")
    cross.add_argument("scenes", nargs="+", help="scene files")
    cross.add_argument("--steps", type=options.steps, default=50, help="steps compared (default 50)")
    options.add_overrides(cross)
    cross.set_defaults(func=cmd_crosscheck)

    add_explain_parser(sub)
    add_animate_parser(sub)
    add_converge_parser(sub)
    add_cost_parser(sub)
    return ap


def _error(message: str) -> None:
    """One line on stderr, ``sph: error: ...``."""
    print("sph: error: " + " ".join(str(message).split()), file=sys.stderr)


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    try:
        return args.func(args)
    except RunDiverged as e:
        _error(e)
        return EXIT_DIVERGED
    except RunInterrupted as e:
        print(f"sph: {e}", file=sys.stderr)
        return EXIT_INTERRUPTED
    except RuntimeError as e:  # e.g. a sweep's worker process died (the message says how to resume)
        _error(e)
        return 1
    except SceneError as e:
        # name the scene file too, unless the message is about the file itself (and names it)
        scene = getattr(args, "scene", None)
        _error(f"{scene}: {e}" if e.path and scene and e.path not in ("--out", "--resume") else e)
        return EXIT_BAD_INPUT
    except ValueError as e:  # engine refusals (size, unknown engine) are input problems too
        _error(e)
        return EXIT_BAD_INPUT
    except BrokenPipeError:  # the reader went away (e.g. `sph explain ... | head`): not an error
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except OSError as e:  # e.g. --out is a file, or the disk is full
        reason = f"{e.strerror}: {e.filename}" if e.filename else (e.strerror or str(e))
        _error(f"cannot write the run folder: {reason}")
        return 1
    except KeyboardInterrupt:
        print("sph: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
