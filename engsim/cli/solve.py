"""``engsim solve``: natural frequencies, modes, axes, static deflection and mount forces (text or JSON)."""

from __future__ import annotations

import json

from engsim.cli.common import UsageError, add_case, add_input, add_json, add_output, add_units, emit, load, wrote

__all__ = ["register", "run"]


def register(subparsers):
    """Add ``solve`` and its options to the top parser's ``subparsers``."""
    from engsim.analysis.linear import NORMALIZATIONS
    from engsim.model.system import DEFAULT_STATIC_RATIO
    p = subparsers.add_parser("solve", help="natural frequencies, modes, axes, static deflection, mount forces")
    add_input(p)
    add_json(p, help="print one JSON object instead of the text report")
    p.add_argument("--ratio", type=float, default=None,
                   help="dynamic/static stiffness ratio for the static deflection: replaces the file's static_ratio, "
                        f"not a mount's own (default: the file's, else {DEFAULT_STATIC_RATIO})")
    p.add_argument("--normalization", choices=NORMALIZATIONS, default="largest",
                   help="mode-shape normalization of the text report (default: largest DOF = +1)")
    p.add_argument("--crank-axis", default=None,
                   help="axis of the torque for the torque roll axis and eTRA: x, y, z or 'a,b,c' in the file's "
                        "coordinates (default: the file's crank_axis, else y)")
    add_units(p, default="SI", help="units of the text report: SI (m, N/m, kg*m^2) or mm (mm, N/mm, N*mm/rad, "
                                    "kg*mm^2); --json is always SI")
    p.add_argument("--ke-mass", choices=("full", "diagonal"), default="full",
                   help="kinetic-energy table of the text report: full mass matrix (default) or its diagonal only "
                        "(the JSON has both)")
    add_output(p, "write the report to this file instead of stdout")
    add_case(p)
    p.set_defaults(func=run)


def _nonfinite(value, key=""):
    """The key of the first NaN/Infinity in a report dict (None when all is finite)."""
    import numpy as np
    if isinstance(value, dict):
        return next((k for k in (_nonfinite(v, f"{key}.{n}" if key else str(n)) for n, v in value.items())
                     if k is not None), None)
    if isinstance(value, (list, tuple)):
        return next((k for k in (_nonfinite(v, f"{key}[{i}]") for i, v in enumerate(value)) if k is not None), None)
    return key if isinstance(value, float) and not np.isfinite(value) else None


def _refuse(report):
    """Exit 0 never prints NaN or Infinity: the report is refused, naming its first such key."""
    from engsim.errors import OptionError
    raise OptionError(f"the result {_nonfinite(report)} is not a finite number: the model is beyond what double "
                      f"precision resolves (ranges: engsim.io.limits); check the input's magnitudes and --ratio")


def _report(sol, args) -> str:
    """The JSON or text report of ``sol`` (refused when a number in it is not finite)."""
    import numpy as np

    from engsim.report.text import format_text, participation_to_dict, to_dict
    if args.json:  # json refuses NaN and Infinity in C; the walk only names the key
        report = to_dict(sol, normalization=args.normalization, ke_mass=args.ke_mass)
        report["modal_participation"] = participation_to_dict(sol)
        try:
            return json.dumps(report, indent=1, allow_nan=False) + "\n"
        except ValueError:
            _refuse(report)
    arrays = [sol.mass_matrix, sol.stiffness_matrix, sol.viscous_matrix, sol.structural_matrix,
              sol.modes.omega2, sol.modes.vectors, sol.kinetic_energy_percent, sol.static.x, sol.static.mounts,
              sol.mount_forces, sol.shapes(args.normalization)]
    if not sol.engine_reduced_reason:  # the engine's axes (not reported for an engine with fewer than six DOF)
        arrays += [sol.elastic.point, sol.elastic.axes, sol.torque_axis, sol.etra.direction, sol.etra.point]
    if not all(np.all(np.isfinite(a)) for a in arrays):
        _refuse(to_dict(sol))
    return format_text(sol, normalization=args.normalization, ke_mass=args.ke_mass, units=args.units)


def run(args) -> int:
    """Solve the input (at ``--case``'s operating point if given) and print or write the report."""
    from engsim.analysis.solution import solve
    from engsim.cli.progress import Progress
    from engsim.io.limits import RATIO_MAX, RATIO_MIN
    if args.ratio is not None and not RATIO_MIN <= args.ratio <= RATIO_MAX:
        raise UsageError(f"--ratio must be positive, between {RATIO_MIN:g} and {RATIO_MAX:g} (the dynamic/static "
                         f"stiffness ratio, 1 to 3 for real mounts), got {args.ratio}")
    crank = None
    if args.crank_axis is not None:
        from engsim.analysis.frf import parse_axis
        crank = parse_axis(args.crank_axis, "--crank-axis")
    progress = Progress("solve")  # quiet unless a stage starts after 2 s (a file of many thousand mounts)
    system = load(args)
    progress(1, 3, "solving")
    if args.case:  # the operating point's tangent model (issue 11)
        from engsim.analysis.operating_point import solve_at
        sol, _ = solve_at(system, args.case, ratio=args.ratio, crank_axis=crank)
    else:
        sol = solve(system, ratio=args.ratio, crank_axis=crank)
    progress(2, 3, "the report")
    emit(_report(sol, args), args.output)
    progress(3, 3, "done")
    progress.close()
    if args.output:
        wrote([args.output])
    return 0
