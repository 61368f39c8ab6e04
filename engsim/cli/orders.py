"""``engsim orders``: the steady response to the crank train's excitation by engine order over rpm: each
mount's force, the C.G. motion, natural frequencies per rpm (gyroscopic), the Campbell diagram's crossings."""

from __future__ import annotations

import sys

from engsim.cli.common import add_case, add_input, add_json, input_path, load, option, wrote

__all__ = ["register", "run"]


def register(subparsers):
    """Add ``orders`` and its options to the top parser's ``subparsers``."""
    p = subparsers.add_parser("orders", help="mount forces and C.G. motion by engine order over rpm from the crank "
                                             "train ([crank_train]); natural frequencies per rpm, Campbell diagram")
    add_input(p)
    p.add_argument("--rpm", default="600:6000:25",
                   help="engine speeds: START:STOP:STEP (STOP included when on the grid), or R1,R2,... "
                        "(default 600:6000:25)")
    p.add_argument("--orders", default=None,
                   help="engine orders, e.g. 0.5,1,1.5,2 (default: the half orders of a four-stroke, the whole "
                        "orders of a two-stroke, that the crank train excites)")
    p.add_argument("--damping", choices=("both", "viscous", "structural", "none"), default="both",
                   help="damping of the mount axes without a frequency-dependent model (default both)")
    add_case(p)
    add_json(p)
    p.add_argument("--csv", help="write the response table (one row per rpm and order) as CSV")
    p.add_argument("--plots", metavar="DIR", help="folder for the plots: each mount's force per order against rpm, "
                                                  "the Campbell diagram, a waterfall of the largest mount force (PNG)")
    p.set_defaults(func=run)


def _numbers(text, flag):
    from engsim.errors import OptionError
    try:
        return [float(v) for v in text.split(",")]
    except ValueError:
        raise OptionError(f"{flag}: expected numbers separated by commas, got {text!r}") from None


def _rpms(text):
    """``--rpm``: ``START:STOP:STEP`` or a list."""
    from engsim.analysis.orders import rpm_range
    from engsim.errors import OptionError
    if ":" in text:
        parts = text.split(":")
        try:
            start, stop, step = (float(v) for v in parts)
        except ValueError:
            raise OptionError(f"--rpm: expected START:STOP:STEP in rpm, e.g. 600:6000:25, got {text!r}") from None
        return option("--rpm", lambda: rpm_range(start, stop, step))
    try:
        return [float(v) for v in text.split(",")]
    except ValueError:
        raise OptionError(f"--rpm: expected START:STOP:STEP (e.g. 600:6000:25) or speeds R1,R2,... in rpm, "
                          f"got {text!r}") from None


def _named(call):
    """``call()``, a message about the library's ``rpms`` or ``orders`` naming ``--rpm`` or ``--orders``."""
    from engsim.errors import OptionError
    try:
        return call()
    except OptionError as exc:
        text = str(exc)
        for name, flag in (("rpms", "--rpm"), ("orders", "--orders")):
            if text.startswith(name + ":"):
                raise OptionError(flag + text[len(name):]) from None
        raise


def _crank_train(args, system):
    """The input's [crank_train], or an InputError naming the file when it has none."""
    from engsim.errors import InputError
    from engsim.io.crank_train import read_crank_train
    path = input_path(args)
    ct = read_crank_train(path, system)
    if ct is None:
        raise InputError("no [crank_train] table: the order response needs the crank train's excitation",
                         path=str(path), field="crank_train",
                         hint="add [crank_train] with its cylinders (see the excitation page of the documentation)")
    return ct


def run(args) -> int:
    """The order response over ``--rpm`` and ``--orders``; the report, CSV and plots asked for."""
    from engsim.analysis.orders import modal_participation, order_response
    from engsim.cli.common import at_case
    from engsim.cli.progress import Progress
    from engsim.io.atomic import write_text_atomic
    from engsim.report import orders as report
    from engsim.report.jsonout import to_json
    system = load(args)
    ct = _crank_train(args, system)
    system = at_case(args, system)
    rpms = _rpms(args.rpm)
    ords = None if args.orders is None else _numbers(args.orders, "--orders")
    progress = Progress("orders")
    written = []
    try:
        progress(0, 2, "response")
        resp = _named(lambda: order_response(system, ct, rpms, ords, damping=args.damping))
        mp = modal_participation(system, resp)
        text = None if args.json else report.format_text(resp, case=args.case, participation=mp)
        payload = to_json(report.to_dict(resp, case=args.case, participation=mp)) if args.json else None
        csv = report.to_csv(resp) if args.csv else None
        if args.plots:
            progress(1, 2, "plots")
            written += report.write_plots(resp, args.plots)
        progress(2, 2, "done")
    finally:
        progress.close()
    if csv is not None:
        write_text_atomic(args.csv, csv)
        written.append(args.csv)
    sys.stdout.write(payload if payload is not None else text)
    if written:
        wrote(written)
    return 0
