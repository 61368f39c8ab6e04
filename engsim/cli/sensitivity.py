"""``engsim sensitivity``: analytic derivatives of the frequencies and kinetic-energy shares by each
parameter."""

from __future__ import annotations

import sys

from engsim.cli.common import UsageError, add_input, add_json, input_path, load

__all__ = ["register", "run"]


def register(subparsers):
    """Add ``sensitivity`` and its options to the top parser's ``subparsers``."""
    from engsim.model.system import DEFAULT_STATIC_RATIO
    p = subparsers.add_parser("sensitivity", help="analytic derivatives of the frequencies and KE shares by each "
                                                  "parameter")
    add_input(p)
    p.add_argument("--parameters", nargs="+", action="extend", metavar="PATTERN",
                   help="fnmatch globs over scalar parameter names, e.g. 'mount1.*' '*.rates.*' engine.mass "
                        "(default: every mount rate, position and angle, every body's mass and inertia)")
    add_json(p, help="print one JSON object instead of the tables")
    p.add_argument("--plot", metavar="FILE", help="heat map of the normalized sensitivities (.png or .svg)")
    p.add_argument("--ratio", type=float, default=None,
                   help="dynamic/static stiffness ratio of the static deflection: replaces the file's static_ratio, "
                        f"not a mount's own (default: the file's, else {DEFAULT_STATIC_RATIO}), as engsim solve")
    p.add_argument("--damped", action="store_true",
                   help="also the damped frequencies and damping ratios (viscous and structural damping)")
    p.set_defaults(func=run)


def run(args) -> int:
    """The sensitivities of the selected parameters: tables or JSON, and the heat map."""
    from engsim.analysis.sensitivity import select_parameters, sensitivities
    from engsim.io import input_units
    from engsim.parameters import ParameterSet
    from engsim.report import sensitivity as report
    from engsim.report.jsonout import to_json
    if args.ratio is not None and not args.ratio > 0:
        raise UsageError(f"--ratio must be positive, got {args.ratio}")
    if args.plot:
        report.check_plot_path(args.plot)  # before any work
    path = input_path(args)
    system = load(args)
    ps = ParameterSet(system, select_parameters(system, args.parameters), units=input_units(path))
    sens = sensitivities(system, ps, ratio=args.ratio, damped=args.damped)
    written = [report.plot_sensitivities(sens, ps, args.plot, title=system.title)] if args.plot else []
    if args.json:
        sys.stdout.write(to_json(report.to_dict(sens, ps)))
    else:
        sys.stdout.write(report.format_text(sens, ps, title=system.title))
    for p in written:  # stdout after the text report; stderr with --json, whose stdout is one JSON object
        (sys.stderr if args.json else sys.stdout).write(f"wrote {p}\n")
    return 0
