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
    p.add_argument("--quantity", action="append", metavar="SPEC", default=None,
                   help="also a forced-response quantity, differentiated by differences: 'NAME key=value ...', "
                        "e.g. 'transmitted_force_n mount=mount1 frequencies_hz=7.5,12 excite=torque:y', "
                        "'loss_peak_hz mount=mount1 axis=compression', 'max_order_mount_force_n orders=1.5,3 "
                        "rpm=600,3000,50' (lists comma-separated; repeat for several)")
    p.set_defaults(func=run)


_LISTS = ("frequencies_hz", "orders", "rpm")


def parse_quantity(text: str):
    """A ForcedQuantity from ``'NAME key=value ...'`` (UsageError naming what is wrong)."""
    from engsim.errors import ModelError
    from engsim.studies.optimize.forced import FORCED_QUANTITIES, ForcedQuantity
    words = str(text).split()
    if not words or words[0] not in FORCED_QUANTITIES:
        raise UsageError(f"--quantity {text!r}: the first word names the quantity ({', '.join(FORCED_QUANTITIES)})")
    keys = {}
    for w in words[1:]:
        key, eq, value = w.partition("=")
        if not eq or not value:
            raise UsageError(f"--quantity {text!r}: expected key=value, got {w!r}")
        if key in _LISTS:
            try:
                keys[key] = [float(v) for v in value.split(",")]
            except ValueError:
                raise UsageError(f"--quantity {text!r}: {key} takes comma-separated numbers, got {value!r}") from None
        else:
            keys[key] = value
    known = ("mount", "frequencies_hz", "excite", "axis", "orders", "rpm")
    bad = sorted(set(keys) - set(known))
    if bad:
        raise UsageError(f"--quantity {text!r}: unknown key {bad[0]!r} ({words[0]} takes "
                         f"{', '.join(FORCED_QUANTITIES[words[0]])})")
    try:
        return ForcedQuantity(words[0], **keys)
    except ModelError as exc:
        raise UsageError(f"--quantity {text!r}: {exc.message}" + (f"; {exc.hint}" if exc.hint else "")) from None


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
    quantities = [parse_quantity(q) for q in (args.quantity or ())]
    path = input_path(args)
    system = load(args)
    ps = ParameterSet(system, select_parameters(system, args.parameters), units=input_units(path))
    forced = _forced(args, path, system, ps, quantities) if quantities else None
    sens = sensitivities(system, ps, ratio=args.ratio, damped=args.damped)
    written = [report.plot_sensitivities(sens, ps, args.plot, title=system.title)] if args.plot else []
    if args.json:
        out = report.to_dict(sens, ps)
        if forced is not None:
            out["forced"] = report.forced_to_dict(forced, ps)
        sys.stdout.write(to_json(out))
    else:
        sys.stdout.write(report.format_text(sens, ps, title=system.title))
        if forced is not None:
            sys.stdout.write("\n" + report.format_forced_text(forced, ps))
    for p in written:  # stdout after the text report; stderr with --json, whose stdout is one JSON object
        (sys.stderr if args.json else sys.stdout).write(f"wrote {p}\n")
    return 0


def _forced(args, path, system, ps, quantities):
    """The forced-response sensitivities (by differences), with progress on stderr."""
    from engsim.cli.progress import Progress
    from engsim.errors import ModelError
    from engsim.io.crank_train import read_crank_train
    from engsim.studies.optimize.forced import check_quantity, forced_sensitivities
    crank = read_crank_train(path, system) if any(q.quantity == "max_order_mount_force_n" for q in quantities) \
        else None
    for q in quantities:
        try:
            check_quantity(system, q)
        except ModelError as exc:
            raise UsageError(f"--quantity {q.quantity}: {exc.message}" + (f"; {exc.hint}" if exc.hint else "")) \
                from None
        if q.quantity == "max_order_mount_force_n" and crank is None:
            raise UsageError("--quantity max_order_mount_force_n needs the input's [crank_train]")
    progress = Progress("sensitivity")
    try:
        progress(0, 1, "forced-response quantities by differences")
        return forced_sensitivities(ps, quantities, crank_train=crank)
    finally:
        progress.close()
