"""``engsim static``: the static equilibrium of each load case on the mount curves (finite rotations)."""

from __future__ import annotations

import json
import sys

from engsim.cli.common import UsageError, add_input, add_json, add_output, emit, input_path, load, wrote

__all__ = ["register", "run"]


def register(subparsers):
    """Add ``static`` and its options to the top parser's ``subparsers``."""
    from engsim.model.system import DEFAULT_STATIC_RATIO
    p = subparsers.add_parser("static", help="static equilibrium of each load case with the mount curves (finite "
                                             "rotations), deflections, limits used, and the tangent modes there")
    add_input(p)
    p.add_argument("--case", metavar="NAME", help="only this load case (default: every [[load_cases]] table)")
    add_json(p, help="print one JSON object instead of the text report")
    p.add_argument("--ratio", type=float, default=None,
                   help="dynamic/static stiffness ratio where neither the mount nor the file gives one: the linear "
                        f"static rate of an axis without a curve and the dynamic tangent (default {DEFAULT_STATIC_RATIO})")
    add_output(p, "write the report to this file instead of stdout")
    p.set_defaults(func=run)


def _equilibria(system, cases, ratio) -> list:
    """The equilibrium of each case, with progress when there are several."""
    from engsim.analysis.operating_point import equilibrium
    from engsim.cli.progress import Progress
    progress = Progress("static") if len(cases) > 1 else None
    ops = []
    try:
        for i, c in enumerate(cases):
            if progress:
                progress(i, len(cases), c.name)
            ops.append(equilibrium(system, c, ratio=ratio))
        if progress:
            progress(len(cases), len(cases), "done")
    finally:
        if progress:
            progress.close()
    return ops


def run(args) -> int:
    """Solve every load case (or ``--case``'s); exit 1 if one did not converge."""
    from engsim.io.limits import RATIO_MAX, RATIO_MIN
    from engsim.report import static as report
    if args.ratio is not None and not RATIO_MIN <= args.ratio <= RATIO_MAX:
        raise UsageError(f"--ratio must be between {RATIO_MIN:g} and {RATIO_MAX:g} (the dynamic/static stiffness "
                         f"ratio, 1 to 3 for real mounts), got {args.ratio}")
    system = load(args)
    if args.case:
        cases = [system.load_case(args.case)]
    else:
        cases = list(system.load_cases)
        if not cases:
            raise UsageError(f"{input_path(args)}: no [[load_cases]] in the input; add one (README: "
                             "'Operating points') or give --case")
    ops = _equilibria(system, cases, args.ratio)
    if args.json:
        try:
            text = json.dumps(report.to_dict(ops), indent=1, allow_nan=False) + "\n"
        except ValueError:  # exit 0 never prints NaN or Infinity
            from engsim.errors import OptionError
            raise OptionError("static: a result is not a finite number: the model is beyond what double precision "
                              "resolves (ranges: engsim.io.limits); check the input's magnitudes") from None
    else:
        text = report.format_text(ops)
    emit(text, args.output)
    if args.output:
        wrote([args.output])
    bad = [op.case.name for op in ops if not op.converged]
    if bad:
        print(f"error: static: load case(s) {', '.join(bad)} did not converge (see iterations, load_reached)",
              file=sys.stderr)
        return 1
    return 0
