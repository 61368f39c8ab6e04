"""``engsim optimize``: the best mount layout of a design file (exit 0 feasible, 1 none found or
``--verify`` failed, 2 bad input)."""

from __future__ import annotations

import sys
from pathlib import Path

from engsim.cli.common import (UsageError, add_case, add_input, add_json, at_case, input_path, load, verify_written,
                               wrote)

__all__ = ["register", "run"]


def register(subparsers):
    """Add ``optimize`` and its options to the top parser's ``subparsers``."""
    p = subparsers.add_parser("optimize", help="find the best mount layout of a design file (exit 0 feasible, "
                                               "1 none found or --verify failed, 2 bad input)")
    add_input(p)
    p.add_argument("--design", required=True, help="design file (TOML): [[variables]], [[constraints]], [objective]")
    p.add_argument("-o", "--output", required=True,
                   help="optimized design, an ordinary engsim TOML input in the input's units (*.toml)")
    add_json(p, help="print one JSON object instead of the before/after report")
    p.add_argument("--seed", type=int, default=0, help="seed of the global phase (default 0; reproducible)")
    p.add_argument("--method", choices=("auto", "local", "global"), default="auto",
                   help="auto: differential evolution then SLSQP polish (default); global: the first only; "
                        "local: the polish from the input design only")
    p.add_argument("--effort", choices=("quick", "normal", "thorough"), default=None,
                   help="how hard the search tries: the defaults of the design file's [optimizer] settings and how "
                        "many polish starts are followed (default: the design file's effort, else normal)")
    p.add_argument("--verify", action="store_true",
                   help="run the optimized design through engsim verify (MuJoCo); exit 1 if it fails")
    p.add_argument("--plot", metavar="FILE", help="convergence plot (.png or .svg)")
    p.add_argument("--tolerance", metavar="rates=P%",
                   help="evaluate the optimum with every mount rate +-P %%: all corners (2^n up to 12 rates, else "
                        "a seeded sample) and a Monte Carlo sample; report the share meeting every constraint")
    add_case(p)
    p.set_defaults(func=run)


def rate_tolerance(text: str) -> float:
    """``--tolerance rates=10%`` -> 10.0."""
    key, _, value = text.partition("=")
    try:
        pct = float(value.strip().rstrip("%"))
    except ValueError:
        pct = float("nan")
    if key.strip() != "rates" or not 0 < pct < 100:
        raise UsageError(f"--tolerance: expected rates=PERCENT% such as rates=10%, got {text!r}")
    return pct


#: The stage of each of the optimizer's progress texts (``"generation 3: objective ..."``): the display
#: writes a line per stage and, within one, at most one every :attr:`Progress.LINE_EVERY_S`.
_STAGES = {"start": "start", "generation": "global search", "polish iteration": "polish",
           "restoration iteration": "restoration"}


def _stages(progress):
    """The optimizer's ``progress(step, total, text)`` as ``progress(step, total, stage, note)``: the stage is
    the phase (``start``, ``global search``, ``polish``), the rest of the text its note."""
    import re
    pattern = re.compile(r"(?P<phase>[a-z ]+?)(?: \d+)?: (?P<note>.*)", re.S)

    def report(step, total, text):
        m = pattern.fullmatch(text)
        if m is None or m.group("phase") not in _STAGES:
            progress(step, total, text)
        else:
            progress(step, total, _STAGES[m.group("phase")], f"- {m.group('note')}")
    return report


def _check(args):
    """The flags that need no input, checked first."""
    from engsim.report import optimize as report
    if args.seed < 0:
        raise UsageError(f"--seed must be an integer >= 0, got {args.seed}")
    if Path(args.output).suffix.lower() != ".toml":
        raise UsageError(f"-o {args.output}: the optimized design is an engsim TOML input; name it *.toml")
    if args.plot and Path(args.plot).suffix.lower() not in report.PLOT_FORMATS:
        raise UsageError(f"--plot {args.plot}: use a .png or .svg extension")
    return rate_tolerance(args.tolerance) if args.tolerance else None


def _verify(result) -> tuple:
    """``--verify``: the design as written through engsim verify: ``(passed, failures)``."""
    checked = result.system
    if checked.preload_stiffness is not None:  # --case: MuJoCo checks the file written (the mounts)
        import dataclasses
        checked = dataclasses.replace(checked, preload_stiffness=None)
        sys.stderr.write("optimize --case --verify: MuJoCo checks the design as written (its mounts, without "
                         "the preload stiffness); engsim verify --case checks an operating point\n")
    return verify_written(checked)


def _crank_train(path, system):
    """The input's ``[crank_train]`` (for ``max_order_mount_force_n``), or None where it has none."""
    from engsim.io.crank_train import read_crank_train
    return read_crank_train(path, system)


def run(args) -> int:
    """Optimize, write the design (also when infeasible: the best found), report; exit 1 unless feasible."""
    from engsim.cli.progress import Progress
    from engsim.io import input_units
    from engsim.io.toml_input import write_toml
    from engsim.report import optimize as report
    from engsim.report.jsonout import to_json
    from engsim.studies.optimize import optimize, read_design
    tolerance = _check(args)
    path = input_path(args)
    system = at_case(args, load(args))
    if args.case:
        sys.stderr.write(f"optimize --case {args.case}: optimizing the linear model at that operating point "
                         "(deflected geometry, rates = dynamic tangent rates, plus the preload's geometric stiffness, "
                         "so the start has engsim static's frequencies); held fixed as the variables change: the "
                         "equilibrium (not re-solved) and the preload stiffness, so the gradients are exact for that "
                         "model, without the equilibrium's own shift; the file written holds the tangent model's "
                         "mounts only (a TOML file cannot carry the preload stiffness)\n")
    units = input_units(path)
    spec = read_design(args.design, system, units=units, crank_train=_crank_train(path, system))
    # (every check before any work)
    progress = Progress("optimize")
    try:
        result = optimize(system, spec, method=args.method, seed=args.seed, effort=args.effort,
                          progress=_stages(progress))
    finally:
        progress.close()
    write_toml(result.system, args.output, units=units)  # also when infeasible: the best design found
    written = [args.output]
    if args.plot:
        written.append(report.plot_convergence(result, args.plot))
    robust = None
    if tolerance is not None:
        from engsim.studies.optimize import robustness
        robust = robustness(system, spec, result.system, tolerance, seed=args.seed)
    verified, failures = _verify(result) if args.verify else (None, ())
    if args.json:
        sys.stdout.write(to_json(report.to_dict(result, verified=verified, robustness=robust)))
    else:
        sys.stdout.write(report.format_text(result, verified=verified, verify_failures=failures, robustness=robust))
    wrote(written)
    return 0 if result.feasible and verified is not False else 1
