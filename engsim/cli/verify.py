"""``engsim verify``: cross-validate the analytic model with MuJoCo (exit 0 pass, 1 a check failed or
could not be completed, 2 bad input)."""

from __future__ import annotations

import sys

from engsim.cli.common import UsageError, add_input, add_json, add_sim_options, input_path, load, option

__all__ = ["register", "run"]


def register(subparsers):
    """Add ``verify`` and its options to the top parser's ``subparsers``."""
    from engsim.model.system import DEFAULT_STATIC_RATIO
    p = subparsers.add_parser("verify", help="cross-validate the analytic model with MuJoCo (exit 0 pass, 1 a check "
                                             "failed or could not be completed, 2 bad input)")
    add_input(p)
    add_sim_options(p, verifying=True)
    p.add_argument("--rtol", type=float, default=1e-3, help="pass threshold on relative frequency error (default 1e-3)")
    p.add_argument("--ratio", type=float, default=None,
                   help="dynamic/static stiffness ratio of the statics check: replaces the file's, not a mount's own "
                        f"(default: the file's, else {DEFAULT_STATIC_RATIO}), as engsim solve")
    add_json(p)
    p.add_argument("--frf", action="store_true",
                   help="also check the forced response (harmonic MuJoCo runs vs the analytic FRF, viscous damping)")
    p.add_argument("--excite", default="torque:crank",
                   help="load of the --frf check (default torque:crank: about the file's crank_axis)")
    p.add_argument("--fit-tables", choices=("maxwell", "hydraulic"), default=None,
                   help="with --frf on measured dynamic-stiffness tables (not time-domain models): check the nearest "
                        "fitted lumped model instead (engsim fit-mount's least-squares fit)")
    p.add_argument("--mjcf", metavar="FILE", default=None,
                   help="check this MuJoCo file as it is instead of generating one (the bodies, sites and tendons "
                        "engsim mjcf writes, under its names; anything else in it takes part)")
    p.add_argument("--case", metavar="NAME", default=None,
                   help="verify at the operating point of this load case instead: MuJoCo settles under it on the "
                        "static curves (vs the Newton equilibrium, 0.1%% of the largest mount force), its "
                        "linearization there (vs the static-tangent M, K to 1e-6, frequencies to 1e-4) and its "
                        "free vibration about the loaded state")
    p.add_argument("--orders", metavar="RPM", type=float, default=None,
                   help="check the crank train ([crank_train]) built mechanically in MuJoCo at this rpm instead: "
                        "held fixed, the load it puts on the body by orders vs engsim excitation (1e-6 of the "
                        "largest order); free on the mounts with viscous damping, each mount's force by orders, "
                        "extrapolated to zero amplitude from two runs, vs engsim orders (1e-3 of the largest "
                        "order force)")
    p.set_defaults(func=run)


def _format_orders(result, path) -> str:
    """The text report of ``verify --orders``."""
    out = [f"{path}: the crank train in MuJoCo at {result.rpm:g} rpm", ""]
    for check, what in ((result.held_fixed, "held fixed: the load on the body vs the excitation"),
                        (result.free, "free on the mounts: the mount forces vs the order response")):
        out.append(f"{what} (step {check.timestep:.3g} s, {check.steps} steps)")
        header = "  order   force error" + ("   moment error" if check.moment_errors else "")
        out.append(header)
        for i, k in enumerate(check.orders):
            row = f"  {k:5g}   {check.errors[i]:11.2e}"
            if check.moment_errors:
                row += f"   {check.moment_errors[i]:12.2e}"
            out.append(row)
        verdict = "PASS" if check.passed else "FAIL"
        out.append(f"  largest {check.max_error:.2e} (tolerance {check.tolerance:g}, of the largest order): {verdict}")
        out.append("")
    out.append("PASS" if result.passed else "FAIL")
    return "\n".join(out) + "\n"


def _run_orders(args) -> int:
    """``verify --orders RPM``: both crank-train checks; exit 2 without ``[crank_train]``."""
    from engsim.cli.progress import Progress
    from engsim.errors import InputError, OptionError
    from engsim.io.crank_train import read_crank_train
    from engsim.report.jsonout import to_json
    from engsim.sim.verify_orders import verify_orders
    if not (args.orders > 0 and args.orders < float("inf")):
        raise UsageError(f"--orders: give a positive engine speed in rpm, got {args.orders:g}")
    system = load(args)
    from engsim.model.system import require_full
    require_full(system, "engsim verify")
    path = input_path(args)
    ct = read_crank_train(path, system)
    if ct is None:
        raise InputError("no [crank_train] table: verify --orders checks the crank train", path=str(path),
                         field="crank_train",
                         hint="add [crank_train] with its cylinders (see the excitation page of the documentation)")
    progress = Progress("verify")
    try:
        result = verify_orders(system, ct, args.orders, progress=lambda text: progress(0, 1, text))
    except OptionError as exc:
        raise OptionError(f"--orders: {exc}") from None
    finally:
        progress.close()
    sys.stdout.write(to_json(result.to_dict()) if args.json else _format_orders(result, path))
    return 0 if result.passed else 1


def run(args) -> int:
    """Every option checked before any run; then the cross-validation, its table or JSON; exit 1 if it failed."""
    from engsim.cli.progress import Progress
    from engsim.report.jsonout import to_json
    from engsim.report.verify import format_table
    from engsim.sim.verify import VerifyOptions, verify
    if not args.rtol > 0:
        raise UsageError(f"--rtol must be positive, got {args.rtol}")
    if args.orders is not None:
        if args.frf or args.case or args.mjcf or args.fit_tables:
            raise UsageError("--orders: not with --frf, --case, --mjcf or --fit-tables (it runs the crank train's "
                             "own two checks)")
        return _run_orders(args)
    system = load(args)
    from engsim.model.system import require_full
    require_full(system, "engsim verify")
    if args.frf:
        from engsim.analysis.frf import parse_excitation
        option("--excite", lambda: parse_excitation(args.excite, system))  # before any run
    ratio = args.ratio  # None: the model's own (a mount's, else the file's, else 1.4), as every command
    if args.case:
        system.load_case(args.case)  # an unknown case is bad input (exit 2) before any run
    if args.fit_tables and not args.frf:
        raise UsageError("--fit-tables: only with --frf (it replaces each measured table by a fitted lumped model "
                         "for the MuJoCo sine dwell)")
    options = VerifyOptions(mounts=args.mounts, rtol=args.rtol, timestep=args.timestep, integrator=args.integrator,
                            ratio=ratio, frf=args.frf, frf_excitation=args.excite, case=args.case,
                            fit_tables=args.fit_tables, mjcf=args.mjcf)
    progress = Progress("verify")
    try:
        result = verify(system, options, progress=progress)
    finally:
        progress.close()
    if args.json:
        doc = result.to_dict()
        for warning in doc["versions"]["warnings"]:  # the text report carries them; JSON readers see them here
            print(f"warning: {warning}", file=sys.stderr)
        sys.stdout.write(to_json(doc))
    else:
        sys.stdout.write(format_table(result))
    return 0 if result.passed else 1
