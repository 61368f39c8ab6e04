"""``engsim dynamic-stiffness``: a frequency-dependent mount axis's |k*| and loss angle against frequency
(the data-sheet plot), and the effective natural frequencies; a hydraulic mount's decoupler by amplitude."""

from __future__ import annotations

import re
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
    p.add_argument("--amplitude", help="peak amplitudes of the mount's deflection, e.g. 0.1mm,0.5mm,1mm (units mm, "
                                       "um or m): one describing-function curve each (a hydraulic mount with a "
                                       "decoupler)")
    p.add_argument("--verify", action="store_true",
                   help="with --amplitude: run a displacement-driven rig of this one mount in MuJoCo (base fixed, "
                        "carried side moved sinusoidally at each amplitude) at 5 frequencies across the band and judge "
                        "the force's first harmonic against the describing function (exit 1 if it fails)")
    add_output(p, "two-panel plot (.png or .svg)")
    p.add_argument("--csv", help="write the curve as CSV")
    add_json(p)
    p.set_defaults(func=run)


_LENGTH = {"m": 1.0, "mm": 1e-3, "um": 1e-6}


def parse_amplitudes(text: str, flag: str = "--amplitude") -> tuple:
    """``"0.1mm,0.5mm,1mm"`` -> (1e-4, 5e-4, 1e-3) m; OptionError naming the item (and ``flag``) otherwise."""
    from engsim.errors import OptionError
    out = []
    for item in text.split(","):
        m = re.fullmatch(r"\s*([0-9]*\.?[0-9]+(?:[eE][-+]?[0-9]+)?)\s*(mm|um|m)\s*", item)
        if not m or not float(m.group(1)) > 0:
            raise OptionError(f"{flag}: {item.strip()!r} is not a positive length with its unit; write e.g. "
                              f"{'--amplitude 0.1mm,0.5mm,1mm' if flag == '--amplitude' else 'TABLE.csv@0.1mm'} "
                              "(units mm, um or m)")
        out.append(float(m.group(1)) * _LENGTH[m.group(2)])
    return tuple(out)


def run(args) -> int:
    """The curve of ``--mount``'s ``--axis``: report, plot and CSV."""
    from engsim.analysis import decoupler as dc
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
    amplitudes = parse_amplitudes(args.amplitude) if args.amplitude else ()
    freqs = frf.frequency_grid(args.fmin, args.fmax, df=args.df, n=args.n)
    curve = ds.stiffness_curve(system, args.mount, args.axis, freqs)
    if amplitudes and not getattr(curve.model, "has_decoupler", False):
        raise OptionError(f"--amplitude: {curve.label} has no decoupler (a hydraulic model with decoupler_mass, "
                          "decoupler_gap and decoupler_stop_stiffness), so its stiffness does not depend on the "
                          "amplitude; leave out --amplitude")
    if args.verify and not amplitudes:
        raise OptionError("--verify: give the amplitudes to check, e.g. --amplitude 0.3mm,1mm")
    described = [dc.described_stiffness(curve.model, freqs, a) for a in amplitudes]
    rigs = _rigs(curve, amplitudes, float(freqs.min()), float(freqs.max())) if args.verify else []
    eff = ds.effective_frequencies(system)
    written = []
    if args.output:
        written.append(rep.plot_amplitudes(curve, described, args.output) if described
                       else rep.plot_curve(curve, args.output))
    if args.csv:
        write_text_atomic(args.csv, rep.curve_to_csv(curve, described))
        written.append(args.csv)
    if args.json:
        out = rep.curve_to_dict(curve, eff)
        if described:
            out["decoupler"] = rep.amplitudes_to_dict(curve, described)
        if rigs:
            out["rig"] = [rep.rig_to_dict(r) for r in rigs]
        sys.stdout.write(to_json(out))
    else:
        text = rep.format_curve(curve, eff)
        if described:
            text += "\n" + "\n".join(rep.format_amplitudes(curve, described)) + "\n"
        if rigs:
            text += "\n" + "\n".join(line for r in rigs for line in rep.format_rig(r)) + "\n"
        sys.stdout.write(text)
    if written:
        wrote(written)
    return 0 if all(r.passed for r in rigs) else 1


#: The rig's frequencies: this many, log-spaced over the band from RIG_FMIN_HZ up (each runs 1 s or 10 periods).
RIG_POINTS = 5
RIG_FMIN_HZ = 2.0


def _rigs(curve, amplitudes, fmin, fmax):
    import numpy as np

    from engsim.cli.progress import Progress
    from engsim.sim.hydro import decoupler_rig
    f = np.geomspace(max(fmin, RIG_FMIN_HZ), max(fmax, max(fmin, RIG_FMIN_HZ)), RIG_POINTS)
    prog = Progress("decoupler rig (MuJoCo)")
    total = len(amplitudes) * len(f)
    out = []
    for i, a in enumerate(amplitudes):
        out.append(decoupler_rig(curve.model, a, f, label=curve.label,
                                 progress=lambda d, n, i=i: prog(i * len(f) + d, total, f"amplitude {a * 1e3:g} mm")))
    prog.close()
    return out
