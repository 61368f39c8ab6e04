"""``engsim frf``: the damped frequency response, transmitted mount forces, idle shake and plots."""

from __future__ import annotations

import sys
from pathlib import Path

from engsim.cli.common import (add_case, add_idle_shake, add_input, add_json, add_output, add_units, at_case, load,
                               option, wrote)

__all__ = ["register", "run", "warn_unused_cylinder_count"]


def register(subparsers):
    """Add ``frf`` and its options to the top parser's ``subparsers``."""
    p = subparsers.add_parser("frf", help="damped frequency response, transmitted mount forces, idle shake, plots")
    add_input(p)
    p.add_argument("--excite", action="append",
                   help="unit load: torque:AXIS[@BODY] or force:AXIS[@POINT], AXIS = x, y, z, a,b,c or crank (the "
                        "crank axis); POINT = X,Y,Z (on the engine), a mount name, a body name (its C.G.) or "
                        "BODY:X,Y,Z; or a unit base displacement base:MOUNT[:AXIS] (a ground-based mount's base "
                        "along compression (default), lateral or fore_aft; per m, per mm with --units mm). "
                        "Repeatable: the inputs act together (loads or base inputs, not both). Default "
                        "torque:crank: about the file's crank_axis, else y")
    p.add_argument("--delay", action="append", metavar="MOUNT=SECONDS",
                   help="delay one base input by SECONDS (response factor exp(-i w tau)); repeatable")
    p.add_argument("--gain", action="append", metavar="MOUNT=G",
                   help="scale one base input by G (-1: anti-phase); repeatable")
    p.add_argument("--crank-axis", default=None,
                   help="the crankshaft direction of torque:crank and the idle shake: x, y, z or 'a,b,c' in the "
                        "file's coordinates (default: the file's crank_axis, else y)")
    p.add_argument("--point", action="append",
                   help="also report the response of this point (X,Y,Z, a mount name, BODY, BODY:X,Y,Z, "
                        "BODY:MOUNT or a [[points]] name; every [[points]] entry is reported anyway); repeatable")
    p.add_argument("--body", help="body whose C.G. response the -o plot shows (default: the engine)")
    p.add_argument("--fmin", type=float, default=1.0, help="Hz (default 1)")
    p.add_argument("--fmax", type=float, default=50.0, help="Hz (default 50)")
    p.add_argument("--df", type=float, help="frequency resolution, Hz (default: 500 points)")
    p.add_argument("--n", type=int, help="number of frequencies (instead of --df)")
    p.add_argument("--damping", choices=("both", "viscous", "structural", "none"), default="both")
    p.add_argument("--method", choices=("direct", "modal"), default="direct",
                   help="direct complex solve, or complex-mode superposition (thesis chapter 3)")
    add_output(p, "FRF plot (.png or .svg)")
    p.add_argument("--plots", help="folder for all plots (FRF, mount forces, KE heatmap, frequency map, the points' "
                   "acceleration; PNG and SVG)")
    p.add_argument("--csv", help="write the FRF table as CSV")
    add_units(p, default="SI", help="translations of the text report, CSV and plots in m (SI) or mm; --json is "
                                    "always SI")
    add_json(p)
    add_idle_shake(p, "idle speed for the idle-shake analysis (with a [crank_train] its load at the firing orders; "
                      "else --cylinders and --torque-amplitude)")
    add_case(p)
    p.set_defaults(func=run)


def _system(args):
    """The input at ``--case``'s operating point, with ``--crank-axis`` replacing the file's crank_axis."""
    from engsim.analysis import frf
    system = at_case(args, load(args))
    if args.crank_axis is not None:  # as solve --crank-axis: replaces the file's crank_axis
        import dataclasses
        crank = option("--crank-axis", lambda: frf.parse_axis(args.crank_axis, "--crank-axis"))
        system = dataclasses.replace(system, crank_axis=tuple(float(v) for v in crank))
    return system


def _pairs(flag, values) -> dict:
    """``{mount: value}`` of ``--delay``/``--gain`` ``MOUNT=NUMBER`` items (OptionError naming the flag)."""
    import math

    from engsim.errors import OptionError
    out = {}
    for item in values or ():
        name, sep, num = item.partition("=")
        try:
            v = float(num) if sep and name.strip() else math.nan
        except ValueError:
            v = math.nan
        if not math.isfinite(v):
            raise OptionError(f"{flag} {item!r}: expected MOUNT=NUMBER (a finite number), e.g. {flag} rear_left="
                              + ("0.12" if flag == "--delay" else "-1"))
        if name.strip() in out:
            raise OptionError(f"{flag} {item!r}: mount {name.strip()} is given twice")
        out[name.strip()] = v
    return out


def _excitations(args, system) -> list:
    """Every ``--excite`` (default torque:crank), with ``--gain`` and ``--delay`` applied to the base inputs."""
    from engsim.analysis import frf
    from engsim.errors import OptionError
    texts = args.excite or ["torque:crank"]
    inputs = [option("--excite", lambda t=t: frf.parse_excitation(t, system)) for t in texts]
    base = [isinstance(e, frf.BaseInput) for e in inputs]
    if any(base) and not all(base):
        raise OptionError("--excite: base inputs (per m of base motion) and forces or torques (per N, N*m) cannot be "
                          "combined in one run (their units differ); run them separately")
    gains, delays = _pairs("--gain", args.gain), _pairs("--delay", args.delay)
    for flag, table in (("--gain", gains), ("--delay", delays)):
        for name in table:
            if not any(b and e.mount == name for b, e in zip(base, inputs)):
                moving = sorted({e.mount for b, e in zip(base, inputs) if b})
                raise OptionError(f"{flag} {name}: not a base input; " + (
                    f"the base inputs are {', '.join(moving)}" if moving else "give --excite base:MOUNT first"))
    return list(frf.with_gains(inputs, system, gains=gains, delays=delays))


def _idle(args, system, crank_train):
    """The idle shake of ``--idle-rpm`` (None without it): from the input's crank train where it has one,
    else the cylinder-count approximation of ``--cylinders`` and ``--torque-amplitude``."""
    from engsim.analysis import frf
    from engsim.errors import OptionError
    if args.idle_rpm is None:
        return None
    if crank_train is not None:
        from engsim.analysis.crank_idle import crank_train_idle_shake
        warn_unused_cylinder_count(args)
        return crank_train_idle_shake(system, crank_train, rpm=args.idle_rpm, harmonics=args.harmonics,
                                      damping=args.damping)
    try:
        amps = [float(v) for v in (args.torque_amplitude or "100").split(",")]
    except ValueError:
        raise OptionError(f"--torque-amplitude: expected N*m values 'A' or 'A1,A2,...', "
                          f"got {args.torque_amplitude!r}") from None
    return frf.idle_shake(system, rpm=args.idle_rpm, cylinders=6 if args.cylinders is None else args.cylinders,
                          amplitude=amps[0] if len(amps) == 1 else amps, harmonics=args.harmonics,
                          damping=args.damping)


def warn_unused_cylinder_count(args):
    """A warning when ``--cylinders`` or ``--torque-amplitude`` is given beside a [crank_train], which
    gives the idle shake's load instead."""
    given = [flag for flag, v in (("--cylinders", args.cylinders), ("--torque-amplitude", args.torque_amplitude))
             if v is not None]
    if given:
        import warnings

        from engsim.errors import InputWarning
        warnings.warn(f"{' and '.join(given)} not used: the input's [crank_train] gives the idle shake's load (its "
                      "cylinders and their excitation at the firing orders)", InputWarning, stacklevel=2)


def _crank_train(args, system):
    """The input's [crank_train] when ``--idle-rpm`` asks for the idle shake (None without either)."""
    if args.idle_rpm is None:
        return None
    from engsim.cli.common import input_path
    from engsim.io.crank_train import read_crank_train
    return read_crank_train(input_path(args), system)


def _plots(args, system, resp, sol, idle, body) -> list:
    """The ``-o`` plot and the ``--plots`` folder's plots: the paths written."""
    from engsim.report import plots
    written = []
    if args.output:
        plots.plot_frf(resp, sol.frequencies_hz, args.output, body=body, units=args.units)
        written.append(args.output)
    if args.plots:
        out = Path(args.plots)
        for ext in (".png", ".svg"):
            for b in system.body_names:
                path = out / (f"frf{ext}" if b == system.body.name else f"frf-{b}{ext}")
                plots.plot_frf(resp, sol.frequencies_hz, path, body=b, units=args.units)
                written.append(path)
            plots.plot_mount_forces(resp, None, sol.frequencies_hz, out / f"mount-forces{ext}", units=args.units)
            plots.plot_ke_heatmap(sol, out / f"kinetic-energy{ext}")
            written += [out / f"mount-forces{ext}", out / f"kinetic-energy{ext}"]
            if system.n_bodies > 1:
                plots.plot_ke_heatmap(sol, out / f"kinetic-energy-bodies{ext}", by_body=True)
                written.append(out / f"kinetic-energy-bodies{ext}")
            plots.plot_frequency_map(sol, out / f"frequency-map{ext}", firing_hz=idle.firing_hz if idle else None)
            written.append(out / f"frequency-map{ext}")
            if len(resp.point_labels):  # every reported point's acceleration, a panel each
                plots.plot_point_acceleration([(p, resp) for p in resp.point_labels], resp.point_labels,
                                              sol.frequencies_hz, out / f"points{ext}", units=args.units)
                written.append(out / f"points{ext}")
    return written


def _dynamic(system, damping):
    """(JSON dict, text) of frf's section on frequency-dependent mounts: the modelled axes, the enlarged
    system's complex modes (lumped models only; none with a table) and the effective natural frequencies."""
    from engsim.analysis import dynamic_stiffness as ds
    from engsim.model.system import StiffnessTable
    from engsim.report import dynamic_stiffness as rep
    axes = ds.dynamic_axes(system)
    eff = ds.effective_frequencies(system)
    out = {"axes": {a.label: rep.model_to_dict(a.model) for a in axes},
           "effective_natural_frequencies": rep.effective_to_dict(eff),
           "note": "K*(w) assembled at every frequency from each model (direct solve); a modelled axis's mount "
                   "force is the force on the base"}
    text = [" FREQUENCY-DEPENDENT MOUNTS (K*(w) at every frequency; mount forces are the forces on the base)"]
    text += [f"   {a.label}: {rep.model_line(a.model)}" for a in axes]
    if any(isinstance(a.model, StiffnessTable) for a in axes):
        text.append("   complex modes: none (a measured table is not a time-domain model; engsim fit-mount fits one)")
    else:
        em = ds.enlarged_modes(system, damping)
        out["enlarged_modes"] = rep.enlarged_modes_to_dict(em)
        text += [""] + rep.format_enlarged_modes(em)
    text += [""] + rep.format_effective(eff)
    return out, "\n".join(text) + "\n"


def run(args) -> int:
    """The response to ``--excite`` over the frequency grid; the report, plots and CSV asked for."""
    from engsim.analysis import frf
    from engsim.analysis.solution import solve
    from engsim.errors import OptionError
    from engsim.io.atomic import write_text_atomic
    from engsim.report import frf as frf_report
    from engsim.report.jsonout import to_json
    system = _system(args)
    ct = _crank_train(args, system)
    exc = _excitations(args, system)
    points = frf.with_named_points(system, [option("--point", lambda p=p: frf.parse_point(p, system))
                                            for p in (args.point or [])])
    freqs = frf.frequency_grid(args.fmin, args.fmax, df=args.df, n=args.n, system=system, n_points=len(points))
    body = args.body or system.body.name
    if body not in system.body_names:
        raise OptionError(f"--body {body!r}: bodies are {', '.join(system.body_names)}")
    resp = frf.frequency_response(system, exc, freqs, points=points, method=args.method, damping=args.damping)
    dyn = _dynamic(system, args.damping) if system.has_dynamic else None  # issue 12
    cm = frf.damped_modes(system, args.damping) if dyn is None else None
    idle = _idle(args, system, ct)
    sol = solve(system)
    written = _plots(args, system, resp, sol, idle, body)
    if args.csv:
        write_text_atomic(args.csv, frf_report.to_csv(resp, units=args.units))
        written.append(args.csv)
    if args.json:
        out = frf_report.to_dict(resp, cm, idle, gravity=system.gravity)
        if dyn is not None:
            out["dynamic_mounts"] = dyn[0]
        sys.stdout.write(to_json(out))
    else:
        sys.stdout.write(frf_report.format_text(resp, cm, idle, units=args.units, gravity=system.gravity))
        if dyn is not None:
            sys.stdout.write("\n" + dyn[1])
    if written:
        wrote(written)
    return 0
