"""``engsim fit-mount``: fit a lumped mount model (maxwell, hydraulic) to a dynamic stiffness table by
least squares in the complex plane."""

from __future__ import annotations

import math
import sys

from engsim.cli.common import add_json

__all__ = ["register", "run"]


def register(subparsers):
    """Add ``fit-mount`` and its options to the top parser's ``subparsers``."""
    p = subparsers.add_parser("fit-mount", help="fit a lumped mount model (maxwell, hydraulic) to a dynamic "
                                                "stiffness table by least squares in the complex plane")
    p.add_argument("table", help="CSV table: frequency_hz,stiffness_n_per_m,loss_angle_deg or "
                                 "frequency_hz,storage_n_per_m,damping_n_s_per_m")
    p.add_argument("--model", choices=("maxwell", "hydraulic"), required=True)
    p.add_argument("--k-b", type=float, default=None, metavar="N_PER_M",
                   help="hydraulic: the bellows stiffness k_b, N/m, known from elsewhere (a table of k*(f) does "
                        "not determine it): the model with this k_b and the fitted k*(f) (default: k_b = 0)")
    add_json(p)
    p.set_defaults(func=run)


def run(args) -> int:
    """Read the table, fit ``--model`` and print the fit."""
    from engsim.analysis import dynamic_stiffness as ds
    from engsim.io.stiffness_table import read_stiffness_table
    from engsim.report import dynamic_stiffness as rep
    from engsim.report.jsonout import to_json
    table = read_stiffness_table(args.table)
    from engsim.errors import OptionError
    if args.k_b is not None and args.model != "hydraulic":
        raise OptionError("--k-b: only the hydraulic model has a bellows stiffness (use --model hydraulic)")
    if args.k_b is not None and not (math.isfinite(args.k_b) and args.k_b >= 0):
        raise OptionError(f"--k-b {args.k_b:g}: the bellows stiffness is a finite number >= 0, N/m")
    fit = ds.fit_mount(table, args.model, k_b=args.k_b)
    if args.json:
        sys.stdout.write(to_json(rep.fit_to_dict(fit)))
    else:
        sys.stdout.write(rep.format_fit(fit))
    return 0
