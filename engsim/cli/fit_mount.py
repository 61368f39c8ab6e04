"""``engsim fit-mount``: fit a lumped mount model (maxwell, hydraulic) to a dynamic stiffness table by
least squares in the complex plane."""

from __future__ import annotations

import sys

from engsim.cli.common import add_json

__all__ = ["register", "run"]


def register(subparsers):
    """Add ``fit-mount`` and its options to the top parser's ``subparsers``."""
    p = subparsers.add_parser("fit-mount", help="fit a lumped mount model (maxwell, hydraulic) to a dynamic "
                                                "stiffness table by least squares in the complex plane")
    p.add_argument("table", help="CSV table: frequency_hz,stiffness_n_per_m,loss_angle_deg")
    p.add_argument("--model", choices=("maxwell", "hydraulic"), required=True)
    add_json(p)
    p.set_defaults(func=run)


def run(args) -> int:
    """Read the table, fit ``--model`` and print the fit."""
    from engsim.analysis import dynamic_stiffness as ds
    from engsim.io.stiffness_table import read_stiffness_table
    from engsim.report import dynamic_stiffness as rep
    from engsim.report.jsonout import to_json
    table = read_stiffness_table(args.table)
    fit = ds.fit_mount(table, args.model)
    if args.json:
        sys.stdout.write(to_json(rep.fit_to_dict(fit)))
    else:
        sys.stdout.write(rep.format_fit(fit))
    return 0
