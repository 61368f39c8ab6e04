"""``engsim report``: one self-contained HTML page of a design (tables, plots, picture; optionally the
MuJoCo verification and mode videos)."""

from __future__ import annotations

import sys
from pathlib import Path

from engsim.cli.common import (UsageError, add_case, add_gl, add_idle_shake, add_input, add_sim_options, command_line,
                               geometry, input_path, load, option, wrote)

__all__ = ["register", "run", "select_report_gl"]


def register(subparsers):
    """Add ``report`` and its options to the top parser's ``subparsers``."""
    from engsim.model.system import DEFAULT_STATIC_RATIO
    p = subparsers.add_parser("report", help="one self-contained HTML page of a design (tables, plots, picture; "
                                             "optionally the MuJoCo verification and mode videos)")
    add_input(p)
    p.add_argument("-o", "--output", required=True, help="the HTML file to write (*.html)")
    p.add_argument("--verify", action="store_true",
                   help="run the MuJoCo cross-validation (engsim verify) and add its table; exit 1 if it fails")
    p.add_argument("--frf", action="append", metavar="EXCITE",
                   help="unit load of a forced-response section, engsim frf --excite syntax (torque:y, force:z@mount1, "
                        "...); repeatable (default torque:crank: about the file's crank_axis)")
    p.add_argument("--fmin", type=float, default=1.0, help="FRF range, Hz (default 1)")
    p.add_argument("--fmax", type=float, default=50.0, help="FRF range, Hz (default 50)")
    p.add_argument("--n", type=int, help="FRF frequencies (default: engsim frf's grid)")
    p.add_argument("--damping", choices=("both", "viscous", "structural", "none"), default="both")
    add_idle_shake(p, "idle speed for the idle-shake table (none without it; with a [crank_train] its load at the "
                      "firing orders)")
    p.add_argument("--orders-rpm", default="600:6000:25", metavar="START:STOP:STEP",
                   help="with a [crank_train]: the speeds of the Campbell diagram and the mount forces by order "
                        "(default 600:6000:25)")
    p.add_argument("--orders", help="with a [crank_train]: engine orders, e.g. 0.5,1,2 (default: half orders up to "
                                    "the cylinder count, as engsim orders)")
    p.add_argument("--excitation-rpm", type=float,
                   help="with a [crank_train]: the speed of the excitation table (default: --idle-rpm, else the "
                        "start of --orders-rpm)")
    p.add_argument("--videos", action="store_true",
                   help="embed one MP4 (H.264) per mode, 640x360, 2 cycles (about 0.1-0.3 MiB each)")
    p.add_argument("--webm", action="store_true",
                   help="with --videos: also embed each video as WebM/VP9, for browsers that cannot play H.264")
    p.add_argument("--include", action="append", metavar="FILE",
                   help="JSON written by engsim optimize/static/calibrate/transient/verify --json: add its tables "
                        "and plots (not re-run); repeatable")
    p.add_argument("--design", help="design file of engsim optimize: its objective and constraints at this design")
    add_case(p)
    p.add_argument("--ratio", type=float, default=None,
                   help=f"dynamic/static stiffness ratio (default: the file's, else {DEFAULT_STATIC_RATIO})")
    p.add_argument("--no-picture", action="store_true", help="leave out the axes picture (needs no OpenGL)")
    p.add_argument("--geometry", help="GEOENG wireframe of the picture and videos (default: the example's, else a box)")
    add_gl(p)
    add_sim_options(p, verifying=True)
    p.add_argument("--rtol", type=float, default=1e-3, help="with --verify: pass threshold (default 1e-3)")
    p.set_defaults(func=run)


def select_report_gl(args):
    """Choose ``--gl`` for the report's picture and videos (before anything imports MuJoCo); a failure
    says how to do without OpenGL."""
    from engsim.render.gl import GLError, select_gl
    try:
        select_gl(args.gl)
    except GLError as exc:
        raise GLError(f"{exc} (or give engsim report --no-picture and leave out --videos: a page without the "
                      "axes picture and the videos needs no OpenGL)") from None


def _check_frf(args, system, crank_train=None) -> tuple:
    """The FRF flags checked against ``system`` before any work: the torque amplitudes."""
    from engsim.analysis import frf
    for e in tuple(args.frf or ("torque:crank",)):
        option("--frf", lambda e=e: frf.parse_excitation(e, system))
    option("--fmin/--fmax", lambda: frf.frequency_grid(args.fmin, args.fmax, n=args.n, system=system))
    try:
        amps = tuple(float(v) for v in (args.torque_amplitude or "100").split(","))
    except ValueError:
        raise UsageError(f"--torque-amplitude: expected N*m values 'A' or 'A1,A2,...', "
                         f"got {args.torque_amplitude!r}") from None
    if args.idle_rpm is not None and crank_train is None:
        option("--idle-rpm", lambda: frf.idle_shake(system, rpm=args.idle_rpm, cylinders=6 if args.cylinders is None else args.cylinders,
                                                     amplitude=amps[0] if len(amps) == 1 else list(amps),
                                                     harmonics=args.harmonics, damping=args.damping))
    elif args.idle_rpm is not None:
        from engsim.analysis.crank_idle import crank_train_idle_shake
        from engsim.cli.frf import warn_unused_cylinder_count
        warn_unused_cylinder_count(args)
        option("--idle-rpm", lambda: crank_train_idle_shake(system, crank_train, rpm=args.idle_rpm,
                                                             harmonics=args.harmonics, damping=args.damping))
    return amps


def _orders_options(args, system, crank_train) -> dict:
    """``--orders-rpm``, ``--orders`` and ``--excitation-rpm`` as ReportOptions' keys, checked against the
    crank train before any work (their defaults without one)."""
    from engsim.analysis.excitation import excitation
    from engsim.analysis.orders import rpm_range
    text = args.orders_rpm
    try:
        rng = tuple(float(v) for v in text.split(":"))
    except ValueError:
        rng = ()
    if len(rng) != 3:
        raise UsageError(f"--orders-rpm: expected START:STOP:STEP in rpm, e.g. 600:6000:25, got {text!r}")
    orders = None
    if args.orders is not None:
        try:
            orders = tuple(float(v) for v in args.orders.split(","))
        except ValueError:
            raise UsageError(f"--orders: expected numbers separated by commas, got {args.orders!r}") from None
    option("--orders-rpm", lambda: rpm_range(*rng))
    if args.excitation_rpm is not None and not args.excitation_rpm > 0:
        raise UsageError(f"--excitation-rpm must be a positive speed in rpm, got {args.excitation_rpm}")
    if crank_train is not None and orders is not None:
        option("--orders", lambda: excitation(system, crank_train, rng[0], orders))
    return {"orders_rpm": rng, "orders": orders, "excitation_rpm": args.excitation_rpm}


def _verify_options(args):
    """``--verify``'s :class:`~engsim.sim.verify.VerifyOptions` (None without it)."""
    if not args.verify:
        return None
    from engsim.sim.verify import VerifyOptions
    if not args.rtol > 0:
        raise UsageError(f"--rtol must be positive, got {args.rtol}")
    ratio = args.ratio  # as engsim verify chooses it: None is the model's own
    return VerifyOptions(mounts=args.mounts, rtol=args.rtol, timestep=args.timestep, integrator=args.integrator,
                         ratio=ratio, case=args.case)


def _options(args, system, path, crank_train=None):
    """ReportOptions from ``engsim report``'s flags (every check before any work)."""
    from engsim.report.html import ReportOptions
    if args.ratio is not None and not args.ratio > 0:
        raise UsageError(f"--ratio must be positive, got {args.ratio}")
    excitations = tuple(args.frf or ("torque:crank",))  # about the file's crank_axis
    amps = _check_frf(args, system, crank_train)
    design = None
    if args.design:
        from engsim.io import input_units
        from engsim.studies.optimize import read_design
        design = read_design(args.design, system, units=input_units(path))
    vopts = _verify_options(args)
    return ReportOptions(ratio=args.ratio, excitations=excitations, fmin=args.fmin, fmax=args.fmax,
                         n_frequencies=args.n, damping=args.damping, idle_rpm=args.idle_rpm,
                         cylinders=6 if args.cylinders is None else args.cylinders, harmonics=args.harmonics, torque_amplitude=amps,
                         picture=not args.no_picture, verify=vopts, videos=args.videos, webm=args.webm,
                         geometry=geometry(args), design=design, case=args.case,
                         **_orders_options(args, system, crank_train))


def run(args) -> int:
    """Build the page (every check first), write it and say its size; exit 1 if ``--verify`` failed."""
    from engsim.cli.progress import Progress
    from engsim.io.atomic import write_text_atomic
    from engsim.report import html
    if Path(args.output).suffix.lower() not in (".html", ".htm"):
        raise UsageError(f"-o {args.output}: the report is one HTML page; name it *.html")
    path = input_path(args)
    system = load(args)
    if args.case:
        system.load_case(args.case)  # an unknown case is bad input (exit 2) before any work
    if not args.no_picture or args.videos:
        select_report_gl(args)  # before anything imports mujoco (--verify's options do)
    from engsim.io.crank_train import read_crank_train
    crank_train = read_crank_train(path, system)
    options = _options(args, system, path, crank_train)
    includes = [html.read_include(p) for p in args.include or []]
    prov = html.provenance(path, command_line(args))
    from engsim.workflows.report import build_report  # after select_gl: it brings MuJoCo in
    progress = Progress("report")
    try:
        text, result = build_report(system, options=options, prov=prov, includes=includes, progress=progress,
                                    crank_train=crank_train)
        write_text_atomic(args.output, text)
    finally:
        progress.close()
    size = f"{result.bytes / 2**20:.2f} MiB" if result.bytes >= 2**20 else f"{result.bytes / 1024:.0f} KiB"
    videos = f", {result.video_bytes / 2**20:.2f} MiB of it videos" if result.video_bytes else ""
    sys.stderr.write(f"report: {len(result.sections)} sections, {size}{videos}"
                     + ("" if result.verified is None else
                        f"; MuJoCo verification {'passed' if result.verified else 'FAILED'}") + "\n")
    wrote([args.output])
    return 1 if result.verified is False else 0
