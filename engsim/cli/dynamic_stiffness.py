"""``engsim dynamic-stiffness``: a frequency-dependent mount axis's |k*| and loss angle against frequency
(the data-sheet plot), and the effective natural frequencies."""

from __future__ import annotations

import sys

from engsim.cli.common import add_input, add_json, add_output, load, wrote

__all__ = ["register", "run"]


def register(subparsers):
    """Add ``dynamic-stiffness`` and its options to the top parser's ``subparsers``."""
    p = subparsers.add_parser("dynamic-stiffness", help="a frequency-dependent mount axis's |k*| and loss angle "
                                                        "against frequency (data-sheet plot), and the effective "
                                                        "natural frequencies")
    add_input(p)
    p.add_argument("--mount", help="the mount (its name)")
    p.add_argument("--axis", choices=("compression", "lateral", "fore_aft"), default=None,
                   help="the local axis (default: the mount's first modelled axis)")
    p.add_argument("--fmin", type=float, default=0.5, help="Hz (default 0.5)")
    p.add_argument("--fmax", type=float, default=50.0, help="Hz (default 50)")
    p.add_argument("--df", type=float, help="frequency resolution, Hz (default: 500 points)")
    p.add_argument("--n", type=int, help="number of frequencies (instead of --df)")
    add_output(p, "two-panel plot (.png or .svg)")
    p.add_argument("--csv", help="write the curve as CSV")
    add_json(p)
    p.set_defaults(func=run)


def run(args) -> int:
    """The curve of ``--mount``'s ``--axis``: report, plot and CSV."""
    from engsim.analysis import dynamic_stiffness as ds
    from engsim.analysis import frf
    from engsim.errors import OptionError
    from engsim.io.atomic import write_text_atomic
    from engsim.report import dynamic_stiffness as rep
    from engsim.report.jsonout import to_json
    system = load(args)
    if not system.has_dynamic:
        raise OptionError("this input has no frequency-dependent mount: add [mounts.dynamic.AXIS] with table = "
                          "\"FILE.csv\" or model = \"hydraulic\"|\"maxwell\" (README: 'Frequency-dependent and "
                          "hydraulic mounts')")
    if args.mount is None:
        raise OptionError("--mount: name the mount (modelled axes: "
                          + ", ".join(a.label for a in ds.dynamic_axes(system)) + ")")
    freqs = frf.frequency_grid(args.fmin, args.fmax, df=args.df, n=args.n)
    curve = ds.stiffness_curve(system, args.mount, args.axis, freqs)
    eff = ds.effective_frequencies(system)
    written = []
    if args.output:
        written.append(rep.plot_curve(curve, args.output))
    if args.csv:
        write_text_atomic(args.csv, rep.curve_to_csv(curve))
        written.append(args.csv)
    if args.json:
        sys.stdout.write(to_json(rep.curve_to_dict(curve, eff)))
    else:
        sys.stdout.write(rep.format_curve(curve, eff))
    if written:
        wrote(written)
    return 0
