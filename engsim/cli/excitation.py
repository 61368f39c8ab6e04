"""``engsim excitation``: the crank train's load on the engine by engine order at one rpm: the free forces
and moments and the torque reaction at the C.G., in total and split into gas, reciprocating, rotating,
counterweight and balance-shaft parts."""

from __future__ import annotations

import math
import sys

from engsim.cli.common import add_input, add_json, input_path, load, option

__all__ = ["register", "run", "to_dict", "format_text"]

#: A magnitude below this share of the largest (of all the forces, or of all the moments, total and parts) is
#: round-off of a cancelled order: its phase is written as 0 (its magnitude as computed in the JSON; 0 in the text).
PHASE_FLOOR = 1e-9


def register(subparsers):
    """Add ``excitation`` and its options to the top parser's ``subparsers``."""
    p = subparsers.add_parser("excitation", help="the crank train's free forces and moments and torque reaction by "
                                                 "engine order at one rpm ([crank_train]), and their parts")
    add_input(p)
    p.add_argument("--rpm", required=True, type=str, help="engine speed, rev/min (> 0)")
    p.add_argument("--orders", default=None,
                   help="engine orders, e.g. 0.5,1,1.5,2 (default: the half orders of a four-stroke up to the "
                        "number of cylinders, at least 4; a two-stroke's whole orders up to twice it)")
    add_json(p)
    p.set_defaults(func=run)


def _number_list(text, flag):
    from engsim.errors import OptionError
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        raise OptionError(f"{flag}: expected numbers separated by commas, got {text!r}") from None
    if not all(math.isfinite(v) for v in values):
        raise OptionError(f"{flag}: expected finite numbers, got {text!r}")
    return values


def _polar(vec, scale):
    mags = [abs(complex(v)) for v in vec]
    phases = [0.0 if m <= PHASE_FLOOR * scale else math.degrees(math.atan2(complex(v).imag, complex(v).real))
              for v, m in zip(vec, mags)]
    return {"magnitude": mags, "phase_deg": phases}


def _scales(loads):
    force = max((abs(complex(v)) for o in loads for v in o.force), default=0.0)
    moment = max((abs(complex(v)) for o in loads for v in o.moment), default=0.0)
    return force, moment


def _all_loads(ex):
    return list(ex.orders) + [o for loads in ex.parts.values() for o in loads]


def _orders(loads, scales):
    fs, ms = scales
    return [{"order": o.order, "force": _polar(o.force, fs), "moment": _polar(o.moment, ms)} for o in loads]


def to_dict(ex) -> dict:
    """The JSON object of an :class:`~engsim.analysis.excitation.Excitation` (keys: docs/schemas)."""
    scales = _scales(_all_loads(ex))
    return {"rpm": ex.rpm, "body": ex.body, "cg": list(ex.cg),
            "units": {"force": "N", "moment": "N*m", "phase": "deg", "cg": "m"},
            "orders": _orders(ex.orders, scales),
            "parts": {name: _orders(loads, scales) for name, loads in ex.parts.items()}}


def format_text(ex, path) -> str:
    """The text report: one row per order, the total, then each part that is not zero."""
    axes = ("x", "y", "z")
    head = (f"{'order':>6}  " + "  ".join(f"{'F' + a + ' N':>10}" for a in axes) + "  "
            + "  ".join(f"{'M' + a + ' N*m':>10}" for a in axes))

    fs, ms = _scales(_all_loads(ex))

    def table(loads):
        rows = [head]
        for o in loads:
            mags = [abs(complex(v)) for v in list(o.force) + list(o.moment)]
            mags = [0.0 if m <= PHASE_FLOOR * (fs if i < 3 else ms) else m for i, m in enumerate(mags)]
            cells = [f"{m:10.4g}" for m in mags]
            rows.append(f"{o.order:6g}  " + "  ".join(cells[:3]) + "  " + "  ".join(cells[3:]))
        return rows

    out = [f"CRANK-TRAIN EXCITATION: {path} at {ex.rpm:g} rpm",
           f"  the load on body {ex.body!r} at its C.G. ({', '.join(f'{c:g}' for c in ex.cg)}) m, global axes;",
           "  amplitudes |F_k| of F(t) = Re(F_k exp(i k w t)), w the crank speed; 0: cancelled (round-off)",
           "", "Total"] + table(ex.orders)
    for name, loads in ex.parts.items():
        if any(abs(complex(v)) > 0 for o in loads for v in o.load):
            out += ["", f"Part: {name}"] + table(loads)
    out += ["", "Phases: in the JSON (degrees, relative to crank angle 0 at t = 0)."]
    return "\n".join(out) + "\n"


def run(args) -> int:
    """The excitation at ``--rpm`` for ``--orders``; exit 2 when the input has no ``[crank_train]``."""
    from engsim.analysis.excitation import excitation
    from engsim.errors import InputError, OptionError
    from engsim.io.crank_train import read_crank_train
    from engsim.report.jsonout import to_json
    rpm = option("--rpm", lambda: _number_list(args.rpm, "--rpm"))
    if len(rpm) != 1:
        raise OptionError(f"--rpm: give one engine speed, got {args.rpm!r}")
    orders = None if args.orders is None else option("--orders", lambda: _number_list(args.orders, "--orders"))
    system = load(args)
    path = input_path(args)
    ct = read_crank_train(path, system)
    if ct is None:
        raise InputError("no [crank_train] table: the excitation needs the crank train", path=str(path),
                         field="crank_train",
                         hint="add [crank_train] with its cylinders (see the excitation page of the documentation)")
    try:
        ex = excitation(system, ct, rpm[0], orders)
    except OptionError as exc:  # the library's rpm or orders, as the command's flag
        flag = "--rpm" if str(exc).startswith("rpm") else "--orders"
        raise OptionError(f"{flag}: {exc}") from None
    sys.stdout.write(to_json(to_dict(ex)) if args.json else format_text(ex, path))
    return 0
