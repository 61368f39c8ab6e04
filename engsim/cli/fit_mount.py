"""``engsim fit-mount``: fit a lumped mount model (maxwell, hydraulic) to a dynamic stiffness table by
least squares in the complex plane; a hydraulic mount with its decoupler to tables measured at several
amplitudes (``TABLE@AMPLITUDE``, ``--decoupler``)."""

from __future__ import annotations

import math
import os
import sys

from engsim.cli.common import add_json

__all__ = ["register", "run", "parse_table_argument"]


def register(subparsers):
    """Add ``fit-mount`` and its options to the top parser's ``subparsers``."""
    p = subparsers.add_parser("fit-mount", help="fit a lumped mount model (maxwell, hydraulic) to a dynamic "
                                                "stiffness table by least squares in the complex plane")
    p.add_argument("table", nargs="+", metavar="TABLE[@AMPLITUDE]",
                   help="CSV table: frequency_hz,stiffness_n_per_m,loss_angle_deg or "
                        "frequency_hz,storage_n_per_m,damping_n_s_per_m; with --decoupler, two or more tables each "
                        "with the peak deflection amplitude it was measured at, e.g. small.csv@0.1mm large.csv@1mm "
                        "(units mm, um or m)")
    p.add_argument("--model", choices=("maxwell", "hydraulic"), required=True)
    p.add_argument("--k-b", type=float, default=None, metavar="N_PER_M",
                   help="hydraulic: the bellows stiffness k_b, N/m, known from elsewhere (a table of k*(f) does "
                        "not determine it): the model with this k_b and the fitted k*(f) (default: k_b = 0)")
    p.add_argument("--decoupler", action="store_true",
                   help="hydraulic: fit the decoupler's mass, damping and gap together with the base model, jointly "
                        "to the tables at their amplitudes (the describing function); needs two or more amplitudes "
                        "and --decoupler-stop-stiffness")
    p.add_argument("--decoupler-stop-stiffness", type=float, default=None, metavar="N_PER_M",
                   help="with --decoupler: the decoupler stop's stiffness, N/m (given, not fitted)")
    p.add_argument("--decoupler-stop-damping", type=float, default=0.0, metavar="N_S_PER_M",
                   help="with --decoupler: the decoupler stop's damping, N*s/m (given, not fitted; default 0)")
    add_json(p)
    p.set_defaults(func=run)


def parse_table_argument(text: str):
    """``"FILE"`` -> (FILE, None); ``"FILE@0.1mm"`` -> (FILE, 1e-4) (a name that exists as a file is a file, even
    with an ``@``); OptionError for an amplitude that is not a length with its unit."""
    from engsim.cli.dynamic_stiffness import parse_amplitudes
    if "@" not in text or os.path.exists(text):
        return text, None
    path, amp = text.rsplit("@", 1)
    (a,) = parse_amplitudes(amp, flag=f"fit-mount {text}") if "," not in amp else (None,)
    if a is None:
        from engsim.errors import OptionError
        raise OptionError(f"fit-mount {text}: one amplitude per table; write e.g. TABLE.csv@0.1mm")
    return path, a


def run(args) -> int:
    """Read the table(s), fit ``--model`` and print the fit."""
    from engsim.analysis import dynamic_stiffness as ds
    from engsim.errors import OptionError
    from engsim.io.stiffness_table import read_stiffness_table
    from engsim.report import dynamic_stiffness as rep
    from engsim.report.jsonout import to_json
    tables = [parse_table_argument(t) for t in args.table]
    if args.k_b is not None and args.model != "hydraulic":
        raise OptionError("--k-b: only the hydraulic model has a bellows stiffness (use --model hydraulic)")
    if args.k_b is not None and not (math.isfinite(args.k_b) and args.k_b >= 0):
        raise OptionError(f"--k-b {args.k_b:g}: the bellows stiffness is a finite number >= 0, N/m")
    if args.decoupler:
        return _run_decoupler(args, tables)
    if args.decoupler_stop_stiffness is not None or args.decoupler_stop_damping != 0.0:
        raise OptionError("--decoupler-stop-stiffness/--decoupler-stop-damping: only with --decoupler")
    if len(tables) > 1 or tables[0][1] is not None:
        raise OptionError("fit-mount: tables at amplitudes (TABLE@AMPLITUDE, several tables) are a decoupler fit: add "
                          "--decoupler --decoupler-stop-stiffness N_PER_M, or give one table without an amplitude")
    table = read_stiffness_table(tables[0][0])
    fit = ds.fit_mount(table, args.model, k_b=args.k_b)
    if args.json:
        sys.stdout.write(to_json(rep.fit_to_dict(fit)))
    else:
        sys.stdout.write(rep.format_fit(fit))
    return 0


def _run_decoupler(args, tables) -> int:
    from engsim.analysis import decoupler as dc
    from engsim.cli.progress import Progress
    from engsim.errors import OptionError
    from engsim.io.stiffness_table import read_stiffness_table
    from engsim.report import dynamic_stiffness as rep
    from engsim.report.jsonout import to_json
    if args.model != "hydraulic":
        raise OptionError("--decoupler: only the hydraulic model has a decoupler (use --model hydraulic)")
    missing = [t for t, a in tables if a is None]
    if missing:
        raise OptionError(f"fit-mount {missing[0]}: with --decoupler each table needs the amplitude it was measured "
                          f"at; write {missing[0]}@0.1mm (units mm, um or m)")
    if len({a for _, a in tables}) < 2:
        raise OptionError("--decoupler: the tables are at one amplitude; the gap is not identifiable from one "
                          "amplitude: give tables measured at two or more amplitudes (TABLE@0.1mm TABLE2@1mm)")
    if args.decoupler_stop_stiffness is None:
        raise OptionError("--decoupler: give the stop's stiffness, --decoupler-stop-stiffness N_PER_M (the tables do "
                          "not fit it; a supplier's or an FE value)")
    for flag, v, pos in (("--decoupler-stop-stiffness", args.decoupler_stop_stiffness, True),
                         ("--decoupler-stop-damping", args.decoupler_stop_damping, False)):
        if not (math.isfinite(v) and (v > 0 if pos else v >= 0)):
            raise OptionError(f"{flag} {v:g}: a finite number {'> 0' if pos else '>= 0'}")
    read = [read_stiffness_table(t) for t, _ in tables]
    progress = Progress("fit-mount")
    try:
        fit = dc.fit_decoupled_mount(read, [a for _, a in tables], stop_stiffness=args.decoupler_stop_stiffness,
                                     stop_damping=args.decoupler_stop_damping, k_b=args.k_b, progress=progress)
    finally:
        progress.close()
    if args.json:
        sys.stdout.write(to_json(rep.decoupler_fit_to_dict(fit)))
    else:
        sys.stdout.write(rep.format_decoupler_fit(fit))
    return 0
