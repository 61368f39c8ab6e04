"""Command line interface: ``engsim <command> ...``. The only module that prints.

Exit codes: 0 success; 1 a check failed or could not be completed (``verify``: a
failed check, or a run that diverged, a blind identification short of modes,
overdamped modes; the message says which and why); 2 bad input or usage only
(including a request beyond a cost limit, which names the option and the limit).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import warnings
from pathlib import Path

import numpy as np

from engsim.errors import EngsimError, InputError, SimulationError

__all__ = ["main"]


class _UsageError(Exception):
    pass


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit code 2
        raise _UsageError(f"{self.prog}: {message}")


def _add_input(p):
    p.add_argument("input", nargs="?", help="input file: ENGSIM legacy (INPUT.2 layout) or engsim TOML (*.toml)")
    p.add_argument("--example", metavar="NAME", help="use a bundled example instead of a file (v6-diesel)")


def _input_path(args) -> Path:
    from engsim.examples import EXAMPLES, example_path
    if args.example and args.input:
        raise _UsageError("give either an input file or --example, not both")
    if args.example:
        if args.example not in EXAMPLES:
            raise _UsageError(f"unknown example {args.example!r}; available: {', '.join(EXAMPLES)}")
        return example_path(args.example)
    if not args.input:
        raise _UsageError("no input: give an input file or --example v6-diesel")
    return Path(args.input)


def _load(args):
    from engsim.io import read_input
    return read_input(_input_path(args))


def _emit(text: str, output):
    if output:
        from engsim.io._atomic import write_text_atomic
        write_text_atomic(output, text)
    else:
        sys.stdout.write(text)


def _cmd_solve(args) -> int:
    from engsim.report.text import format_text, to_dict
    from engsim.analysis.solution import solve
    from engsim.errors import OptionError
    from engsim.io.limits import RATIO_MAX, RATIO_MIN
    if not RATIO_MIN <= args.ratio <= RATIO_MAX:
        raise _UsageError(f"--ratio must be positive, between {RATIO_MIN:g} and {RATIO_MAX:g} (the dynamic/static "
                          f"stiffness ratio, 1 to 3 for real mounts; engsim.io.limits.RATIO_MIN/MAX), got {args.ratio}")
    from engsim.analysis.frf import parse_axis
    sol = solve(_load(args), ratio=args.ratio, crank_axis=parse_axis(args.crank_axis, "--crank-axis"))

    def nonfinite(value, key=""):
        """The key of the first NaN/Infinity in a report dict (None when all is finite)."""
        if isinstance(value, dict):
            return next((k for k in (nonfinite(v, f"{key}.{n}" if key else str(n)) for n, v in value.items())
                         if k is not None), None)
        if isinstance(value, (list, tuple)):
            return next((k for k in (nonfinite(v, f"{key}[{i}]") for i, v in enumerate(value)) if k is not None),
                        None)
        return key if isinstance(value, float) and not np.isfinite(value) else None

    def refuse(report):
        raise OptionError(f"the result {nonfinite(report)} is not a finite number: the model is beyond what double "
                          f"precision resolves (ranges: engsim.io.limits); check the input's magnitudes and --ratio")

    # exit 0 never prints NaN or Infinity: json refuses them in C; the walk only names the key
    if args.json:
        report = to_dict(sol, normalization=args.normalization, ke_mass=args.ke_mass)
        try:
            text = json.dumps(report, indent=1, allow_nan=False) + "\n"
        except ValueError:
            refuse(report)
        _emit(text, args.output)
    else:
        arrays = [sol.mass_matrix, sol.stiffness_matrix, sol.viscous_matrix, sol.structural_matrix,
                  sol.modes.omega2, sol.modes.vectors, sol.kinetic_energy_percent, sol.elastic.point,
                  sol.elastic.axes, sol.torque_axis, sol.static.x, sol.static.mounts, sol.mount_forces,
                  sol.etra.direction, sol.etra.point, sol.shapes(args.normalization)]
        if not all(np.all(np.isfinite(a)) for a in arrays):
            refuse(to_dict(sol))
        _emit(format_text(sol, normalization=args.normalization, ke_mass=args.ke_mass), args.output)
    return 0


def _cmd_convert(args) -> int:
    from engsim.io import input_format, write_input
    from engsim.io.toml_input import write_toml
    system = _load(args)
    fmt = args.to or input_format(args.output)
    if fmt == "toml":
        write_toml(system, args.output, units=args.units)
    else:
        write_input(system, args.output, "legacy")
    return 0


def _geometry(args):
    from engsim.examples import EXAMPLES, example_path
    from engsim.io import read_geoeng
    if getattr(args, "geometry", None):
        return read_geoeng(args.geometry)
    if args.example and args.example in EXAMPLES:
        return read_geoeng(example_path(args.example, "geometry"))
    return None


def _cmd_mjcf(args) -> int:
    from engsim.io._atomic import write_text_atomic
    from engsim.sim.spec import build_spec, to_xml
    system = _load(args)
    spec = build_spec(system, mounts=args.mounts, gravity=args.gravity, geometry=_geometry(args),
                      timestep=args.timestep, integrator=args.integrator)
    spec.compile()  # fail before writing anything
    write_text_atomic(args.output, to_xml(spec))
    _wrote([args.output])
    return 0


class _Progress:
    """Progress of a long command on stderr: nothing for the first ~2 s (quick
    commands stay quiet), then a bar redrawn in place on a terminal, or one
    line per new stage otherwise.  Called as ``progress(done, total, stage)``."""

    DELAY_S = 2.0

    def __init__(self, what: str, stream=None):
        self.what = what
        self.stream = stream or sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.t0 = time.perf_counter()
        self.last_draw = 0.0
        self.last_stage = None
        self.shown = False

    def __call__(self, done: int, total: int, stage: str = ""):
        now = time.perf_counter()
        if now - self.t0 < self.DELAY_S:
            return
        if self.tty:
            if done < total and now - self.last_draw < 0.1:
                return
            width = 30
            fill = int(round(width * done / max(total, 1)))
            self.stream.write(f"\r{self.what} [{'#' * fill}{'.' * (width - fill)}] {done}/{total} {stage:<24}")
        elif stage != self.last_stage:
            self.stream.write(f"{self.what}: {done}/{total} {stage} ({now - self.t0:.0f} s)\n")
        self.stream.flush()
        self.last_draw, self.last_stage, self.shown = now, stage, True

    def close(self):
        if self.shown and self.tty:
            self.stream.write("\n")
            self.stream.flush()


def _wrote(paths):
    """Name the files a command wrote (stderr, so stdout stays for data)."""
    paths = [Path(p) for p in paths]
    if len(paths) == 1:
        sys.stderr.write(f"wrote {paths[0]}\n")
        return
    folders = {p.parent for p in paths}
    where = f" in {folders.pop()}/" if len(folders) == 1 else ""
    sys.stderr.write(f"wrote {len(paths)} files{where}: {', '.join(p.name if where else str(p) for p in paths)}\n")


def _option(name, parse):
    """``parse()``, its OptionError naming the command-line option ``name``."""
    from engsim.errors import OptionError
    try:
        return parse()
    except OptionError as exc:
        text = str(exc)
        raise OptionError(text if text.startswith(name) else f"{name}: {text}") from None


def _cmd_verify(args) -> int:
    from engsim.report.verify import format_table
    from engsim.sim.verify import VerifyOptions, verify
    if not args.rtol > 0:
        raise _UsageError(f"--rtol must be positive, got {args.rtol}")
    system = _load(args)
    if args.frf:
        from engsim.analysis.frf import parse_excitation
        _option("--excite", lambda: parse_excitation(args.excite, system))  # before any run
    options = VerifyOptions(mounts=args.mounts, rtol=args.rtol, timestep=args.timestep, integrator=args.integrator,
                            ratio=args.ratio, frf=args.frf, frf_excitation=args.excite)
    progress = _Progress("verify")
    try:
        result = verify(system, options, progress=progress)
    finally:
        progress.close()
    if args.json:
        sys.stdout.write(json.dumps(result.to_dict(), indent=1) + "\n")
    else:
        sys.stdout.write(format_table(result))
    return 0 if result.passed else 1


def _render_options(args):
    from engsim.render.video import RenderOptions
    width, height = args.width, args.height
    if args.resolution:
        try:
            width, height = (int(v) for v in args.resolution.lower().split("x"))
        except ValueError:
            raise _UsageError(f"--resolution: expected WIDTHxHEIGHT such as 1280x720, got {args.resolution!r}") from None
    cycles = args.cycles
    if getattr(args, "duration", None) is not None:
        if not args.duration > 0:
            raise _UsageError(f"--duration must be positive, got {args.duration}")
        cycles = args.duration / args.seconds_per_cycle
    extra = {"timestep": args.timestep} if getattr(args, "timestep", None) is not None else {}
    return RenderOptions(width=width, height=height, fps=args.fps, cycles=cycles,
                         seconds_per_cycle=args.seconds_per_cycle, view=tuple(args.view),
                         draw_mounts=not args.no_mounts, title=args.title, exaggeration=args.exaggeration,
                         simulated=getattr(args, "simulated", False), preset=args.preset, **extra)


def _prepare_render(args, check=None):
    """Load the input (``check(system)`` validates options against it) and
    choose the GL backend BEFORE mujoco is imported."""
    from engsim.render.gl import select_gl
    system = _load(args)
    if check is not None:
        check(system)
    geometry = _geometry(args)
    select_gl(args.gl)
    options = _render_options(args)
    return system, geometry, options


def _mode_number(text, system, *, allow_all):
    """1-based mode number of ``--mode`` (1..6n), or "all"."""
    n = system.n_dof
    expected = f"1..{n}" + (" or all" if allow_all else "")
    if allow_all and str(text) == "all":
        return "all"
    try:
        mode = int(text)
    except ValueError:
        raise _UsageError(f"--mode: expected {expected}, got {text!r}") from None
    if not 1 <= mode <= n:
        raise _UsageError(f"--mode: expected {expected}, got {mode}")
    return mode


#: File extensions that name a picture or a video, not the folder ``animate --mode all`` needs.
_MEDIA_SUFFIXES = (".mp4", ".mov", ".mkv", ".avi", ".webm", ".gif", ".png", ".jpg", ".jpeg")


def _cmd_animate(args) -> int:
    picked = {}

    def check(system):
        picked["mode"] = mode = _mode_number(args.mode, system, allow_all=True)
        out = Path(args.output)
        if mode != "all" and out.is_dir():
            raise _UsageError(f"-o {args.output} is a folder; give a file name such as mode{mode}.mp4")
        if mode == "all" and ((out.exists() and not out.is_dir()) or out.suffix.lower() in _MEDIA_SUFFIXES):
            raise _UsageError(f"-o {args.output}: --mode all writes one video per mode and all-modes.mp4, so it needs "
                              f"a folder (e.g. -o {out.with_suffix('')}/); for one mode give --mode N")

    system, geometry, options = _prepare_render(args, check)
    from engsim.render import video as render
    progress = _Progress("animate")
    try:
        if picked["mode"] == "all":
            paths = render.animate_all(system, args.output, geometry=geometry, options=options, progress=progress)
        else:
            paths = [render.animate_mode(system, picked["mode"], args.output, geometry=geometry, options=options,
                                         progress=progress)]
    finally:
        progress.close()
    _wrote(paths)
    return 0


def _cmd_picture(args) -> int:
    if (args.mode is None) == (not args.axes):
        raise _UsageError("give either --axes or --mode N")

    def check(system):
        if args.mode is not None:
            _mode_number(args.mode, system, allow_all=False)

    system, geometry, options = _prepare_render(args, check)
    from engsim.render import video as render
    if args.axes:
        path = render.picture_axes(system, args.output, geometry=geometry, options=options)
    else:
        path = render.picture_mode(system, args.mode, args.output, geometry=geometry, options=options)
    _wrote([path])
    return 0


def _add_render_options(p, *, video):
    p.add_argument("-o", "--output", required=True,
                   help="output file (.mp4 / .png); with --mode all, a folder" if video else "output PNG file")
    p.add_argument("--gl", choices=("auto", "egl", "osmesa"), default="auto",
                   help="offscreen OpenGL backend (default: auto, the first that works)")
    p.add_argument("--view", type=float, nargs=3, default=(10.0, 10.0, 3.0), metavar=("X", "Y", "Z"),
                   help="direction from which the camera looks at the C.G., like ENGSIM's VIEWPOINT (default 10 10 3)")
    p.add_argument("--no-mounts", action="store_true", help="do not draw the mounts")
    p.add_argument("--title", help="title line in the banner")
    p.add_argument("--geometry", help="GEOENG wireframe (default: the example's, else a box)")
    p.add_argument("--width", type=int, default=1280, help="pixels (default 1280)")
    p.add_argument("--height", type=int, default=720, help="pixels (default 720)")
    p.add_argument("--resolution", help="WIDTHxHEIGHT, instead of --width/--height")
    p.add_argument("--exaggeration", type=float, default=0.05,
                   help="largest point displacement as a fraction of the engine size (default 0.05)")
    p.add_argument("--fps", type=int, default=30, help="frames per second (default 30)")
    p.add_argument("--cycles", type=float, default=3.0, help="video length in mode cycles (default 3)")
    p.add_argument("--seconds-per-cycle", type=float, default=1.0, help="slow motion: video seconds per cycle (default 1)")
    p.add_argument("--preset", default="ultrafast", help="libx264 preset (default ultrafast)")
    if video:
        p.add_argument("--duration", type=float, help="video length in seconds (instead of --cycles)")
        p.add_argument("--simulated", action="store_true",
                       help="overlay the MuJoCo free vibration of the same mode as a translucent second engine")
        from engsim.sim.defaults import DEFAULT_TIMESTEP
        p.add_argument("--timestep", type=float,
                       help=f"MuJoCo timestep of the --simulated run, s (default {DEFAULT_TIMESTEP}, RK4)")


def _cmd_frf(args) -> int:
    from engsim.analysis import frf
    from engsim.analysis.solution import solve
    from engsim.errors import OptionError
    from engsim.io._atomic import write_text_atomic
    from engsim.report import frf as frf_report
    from engsim.report import plots
    system = _load(args)
    exc = _option("--excite", lambda: frf.parse_excitation(args.excite, system))
    points = [_option("--point", lambda p=p: frf.parse_point(p, system)) for p in (args.point or [])]
    freqs = frf.frequency_grid(args.fmin, args.fmax, df=args.df, n=args.n, system=system, n_points=len(points))
    body = args.body or system.body.name
    if body not in system.body_names:
        raise OptionError(f"--body {body!r}: bodies are {', '.join(system.body_names)}")
    resp = frf.frequency_response(system, exc, freqs, points=points, method=args.method, damping=args.damping)
    cm = frf.damped_modes(system, args.damping)
    idle = None
    if args.idle_rpm is not None:
        try:
            amps = [float(v) for v in args.torque_amplitude.split(",")]
        except ValueError:
            raise OptionError(f"--torque-amplitude: expected N*m values 'A' or 'A1,A2,...', "
                              f"got {args.torque_amplitude!r}") from None
        idle = frf.idle_shake(system, rpm=args.idle_rpm, cylinders=args.cylinders,
                              amplitude=amps[0] if len(amps) == 1 else amps, harmonics=args.harmonics,
                              damping=args.damping)
    sol = solve(system)
    if args.output:
        plots.plot_frf(resp, sol.frequencies_hz, args.output, body=body)
    if args.plots:
        out = Path(args.plots)
        for ext in (".png", ".svg"):
            for b in system.body_names:
                plots.plot_frf(resp, sol.frequencies_hz, out / (f"frf{ext}" if b == system.body.name else f"frf-{b}{ext}"),
                               body=b)
            plots.plot_mount_forces(resp, None, sol.frequencies_hz, out / f"mount-forces{ext}")
            plots.plot_ke_heatmap(sol, out / f"kinetic-energy{ext}")
            if system.n_bodies > 1:
                plots.plot_ke_heatmap(sol, out / f"kinetic-energy-bodies{ext}", by_body=True)
            plots.plot_frequency_map(sol, out / f"frequency-map{ext}", firing_hz=idle.firing_hz if idle else None)
    if args.csv:
        write_text_atomic(args.csv, frf_report.to_csv(resp))
    if args.json:
        sys.stdout.write(json.dumps(frf_report.to_dict(resp, cm, idle), indent=1) + "\n")
        return 0
    sys.stdout.write(frf_report.format_text(resp, cm, idle))
    return 0


def _cmd_batch(args) -> int:
    import glob
    from engsim.studies import batch
    from engsim.studies.design import read_study
    files = []
    for pattern in args.inputs or []:
        matches = sorted(glob.glob(pattern, recursive=True))
        if not matches and not any(c in pattern for c in "*?["):
            matches = [pattern]  # a plain name that does not exist: recorded as a failed case
        if not matches:
            raise _UsageError(f"no file matches {pattern!r}")
        files += matches
    studies = [read_study(p) for p in args.study or []]
    if not files and not studies:
        raise _UsageError("nothing to run: give input files/globs and/or --study FILE")
    if args.animate:
        from engsim.render.gl import select_gl
        select_gl(args.gl)
    executor = batch.make_executor(args.scheduler, args.workers)
    last = [0.0]

    def progress(done, failed, total, rate):
        now = time.perf_counter()
        if now - last[0] > 0.2 or done == total:
            last[0] = now
            sys.stderr.write(f"\r[{done}/{total}] failed {failed}  {rate:.1f} cases/s ")
            sys.stderr.flush()

    vopts = None
    if args.verify:
        from engsim.sim.verify import VerifyOptions
        vopts = VerifyOptions(mounts=args.mounts, rtol=args.rtol, timestep=args.timestep, integrator=args.integrator,
                              ratio=args.ratio, frf=args.frf)
    options = batch.BatchOptions(ratio=args.ratio, verify=vopts, animate=args.animate)
    try:
        summary = batch.run_batch(args.output, files=files, studies=studies, options=options, executor=executor,
                                  resume=args.resume, progress=progress)
    finally:
        executor.close()
    sys.stderr.write("\n")
    o = [f"batch: {summary.total} cases, {summary.done} run, {summary.skipped} already done, {summary.failed} failed, "
         f"{summary.seconds:.1f} s -> {args.output}/results.jsonl, summary.csv, summary.json", ""]
    if summary.stats:
        o.append(f"{'mode':>6} {'min Hz':>9} {'p5':>9} {'median':>9} {'p95':>9} {'max Hz':>9}")
        for name, st in summary.stats.items():
            o.append(f"{name[4:-3]:>6} {st['min']:9.3f} {st['p5']:9.3f} {st['median']:9.3f} {st['p95']:9.3f} {st['max']:9.3f}")
    for name, share in summary.targets.items():
        val = share["all_modes"] if isinstance(share, dict) else share
        o.append(f"target {name}: {val * 100:.1f} % of cases")
    sys.stdout.write("\n".join(o) + "\n")
    return 1 if summary.failed else 0


def _cmd_sensitivity(args) -> int:
    from engsim.analysis.sensitivity import select_parameters, sensitivities
    from engsim.io import input_units
    from engsim.parameters import ParameterSet
    from engsim.report import sensitivity as report
    if not args.ratio > 0:
        raise _UsageError(f"--ratio must be positive, got {args.ratio}")
    if args.plot:
        report.check_plot_path(args.plot)  # before any work
    path = _input_path(args)
    system = _load(args)
    ps = ParameterSet(system, select_parameters(system, args.parameters), units=input_units(path))
    sens = sensitivities(system, ps, ratio=args.ratio, damped=args.damped)
    written = [report.plot_sensitivities(sens, ps, args.plot, title=system.title)] if args.plot else []
    if args.json:
        sys.stdout.write(json.dumps(report.to_dict(sens, ps), indent=1) + "\n")
    else:
        sys.stdout.write(report.format_text(sens, ps, title=system.title))
    for p in written:  # stdout after the text report; stderr with --json, whose stdout is one JSON object
        (sys.stderr if args.json else sys.stdout).write(f"wrote {p}\n")
    return 0


def _cmd_optimize(args) -> int:
    from engsim.io import input_units
    from engsim.io.toml_input import write_toml
    from engsim.report import optimize as report
    from engsim.studies.optimize import optimize, read_design
    if args.seed < 0:
        raise _UsageError(f"--seed must be an integer >= 0, got {args.seed}")
    if Path(args.output).suffix.lower() != ".toml":
        raise _UsageError(f"-o {args.output}: the optimized design is an engsim TOML input; name it *.toml")
    if args.plot and Path(args.plot).suffix.lower() not in report.PLOT_FORMATS:
        raise _UsageError(f"--plot {args.plot}: use a .png or .svg extension")
    tolerance = _rate_tolerance(args.tolerance) if args.tolerance else None
    path = _input_path(args)
    system = _load(args)
    units = input_units(path)
    spec = read_design(args.design, system, units=units)  # every check before any work
    progress = _Progress("optimize")
    try:
        result = optimize(system, spec, method=args.method, seed=args.seed, progress=progress)
    finally:
        progress.close()
    write_toml(result.system, args.output, units=units)  # also when infeasible: the best design found
    written = [args.output]
    if args.plot:
        written.append(report.plot_convergence(result, args.plot))
    robust = None
    if tolerance is not None:
        from engsim.studies.optimize import robustness
        robust = robustness(system, spec, result.system, tolerance, seed=args.seed)
    verified, failures = None, ()
    if args.verify:
        from engsim.sim.verify import verify
        vprogress = _Progress("verify")
        try:
            check = verify(result.system, progress=vprogress)
        finally:
            vprogress.close()
        verified, failures = bool(check.passed), tuple(check.to_dict().get("failures", ()))
    if args.json:
        sys.stdout.write(json.dumps(report.to_dict(result, verified=verified, robustness=robust), indent=1) + "\n")
    else:
        sys.stdout.write(report.format_text(result, verified=verified, verify_failures=failures, robustness=robust))
    _wrote(written)
    return 0 if result.feasible and verified is not False else 1


def _rate_tolerance(text: str) -> float:
    """``--tolerance rates=10%`` -> 10.0."""
    key, _, value = text.partition("=")
    try:
        pct = float(value.strip().rstrip("%"))
    except ValueError:
        pct = float("nan")
    if key.strip() != "rates" or not 0 < pct < 100:
        raise _UsageError(f"--tolerance: expected rates=PERCENT% such as rates=10%, got {text!r}")
    return pct


def _add_sim_options(p):
    from engsim.sim.defaults import DEFAULT_INTEGRATOR, DEFAULT_TIMESTEP, MOUNT_BACKENDS
    p.add_argument("--mounts", choices=MOUNT_BACKENDS, default="tendon",
                   help="mount model: spring-damper tendons (exact to first order) or soft connect constraints")
    p.add_argument("--timestep", type=float, default=DEFAULT_TIMESTEP, help=f"s (default {DEFAULT_TIMESTEP})")
    p.add_argument("--integrator", default=DEFAULT_INTEGRATOR, choices=("RK4", "Euler", "implicit", "implicitfast"),
                   help=f"MuJoCo integrator (default {DEFAULT_INTEGRATOR})")


def _build_parser():
    from engsim.analysis.linear import NORMALIZATIONS
    from engsim.analysis.solution import DEFAULT_STATIC_RATIO
    top = _Parser(prog="engsim", description="Rigid-body engine-on-mounts dynamics (ENGSIM), cross-validated by MuJoCo.")
    top.add_argument("--version", action="store_true", help="print the version and exit")
    sub = top.add_subparsers(dest="command", parser_class=_Parser)

    p = sub.add_parser("solve", help="natural frequencies, modes, axes, static deflection, mount forces")
    _add_input(p)
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the text report")
    p.add_argument("--ratio", type=float, default=DEFAULT_STATIC_RATIO,
                   help=f"dynamic/static stiffness ratio for the static deflection (default {DEFAULT_STATIC_RATIO})")
    p.add_argument("--normalization", choices=NORMALIZATIONS, default="largest",
                   help="mode-shape normalization of the text report (default: largest DOF = +1)")
    p.add_argument("--crank-axis", default="y", help="axis of the torque for the torque roll axis: x, y, z or 'a,b,c'")
    p.add_argument("--ke-mass", choices=("full", "diagonal"), default="full",
                   help="kinetic-energy table of the text report: full mass matrix (default) or its diagonal only "
                        "(the JSON has both)")
    p.add_argument("-o", "--output", help="write the report to this file instead of stdout")
    p.set_defaults(func=_cmd_solve)

    p = sub.add_parser("convert", help="convert between ENGSIM legacy input and engsim TOML")
    _add_input(p)
    p.add_argument("-o", "--output", required=True, help="output file (*.toml for TOML, anything else legacy)")
    p.add_argument("--to", choices=("toml", "legacy"), help="output format (default: from the extension)")
    p.add_argument("--units", choices=("SI", "mm"), default="SI", help="unit system of TOML output")
    p.set_defaults(func=_cmd_convert)

    p = sub.add_parser("mjcf", help="write the MuJoCo model (MJCF) of a system")
    _add_input(p)
    p.add_argument("-o", "--output", required=True, help="output MJCF file")
    _add_sim_options(p)
    p.add_argument("--gravity", action="store_true",
                   help="gravity on, mounts pre-stretched so the start pose is the static equilibrium")
    p.add_argument("--geometry", help="GEOENG wireframe for the visual (default: the example's, else a box)")
    p.set_defaults(func=_cmd_mjcf)

    p = sub.add_parser("verify", help="cross-validate the analytic model with MuJoCo (exit 0 pass, 1 a check failed "
                                      "or could not be completed, 2 bad input)")
    _add_input(p)
    _add_sim_options(p)
    p.add_argument("--rtol", type=float, default=1e-3, help="pass threshold on relative frequency error (default 1e-3)")
    p.add_argument("--ratio", type=float, default=DEFAULT_STATIC_RATIO,
                   help=f"dynamic/static stiffness ratio of the statics check (default {DEFAULT_STATIC_RATIO})")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--frf", action="store_true",
                   help="also check the forced response (harmonic MuJoCo runs vs the analytic FRF, viscous damping)")
    p.add_argument("--excite", default="torque:y", help="load of the --frf check (default torque:y)")
    p.set_defaults(func=_cmd_verify)
    p = sub.add_parser("frf", help="damped frequency response, transmitted mount forces, idle shake, plots")
    _add_input(p)
    p.add_argument("--excite", default="torque:y",
                   help="unit load: torque:AXIS[@BODY] or force:AXIS[@POINT], POINT = X,Y,Z (on the engine), "
                        "a mount name, a body name (its C.G.) or BODY:X,Y,Z (default torque:y)")
    p.add_argument("--point", action="append",
                   help="also report the response of this point (X,Y,Z, a mount name, BODY, BODY:X,Y,Z or "
                        "BODY:MOUNT); repeatable")
    p.add_argument("--body", help="body whose C.G. response the -o plot shows (default: the engine)")
    p.add_argument("--fmin", type=float, default=1.0, help="Hz (default 1)")
    p.add_argument("--fmax", type=float, default=50.0, help="Hz (default 50)")
    p.add_argument("--df", type=float, help="frequency resolution, Hz (default: 500 points)")
    p.add_argument("--n", type=int, help="number of frequencies (instead of --df)")
    p.add_argument("--damping", choices=("both", "viscous", "structural", "none"), default="both")
    p.add_argument("--method", choices=("direct", "modal"), default="direct",
                   help="direct complex solve, or complex-mode superposition (thesis chapter 3)")
    p.add_argument("-o", "--output", help="FRF plot (.png or .svg)")
    p.add_argument("--plots", help="folder for all plots (FRF, mount forces, KE heatmap, frequency map; PNG and SVG)")
    p.add_argument("--csv", help="write the FRF table as CSV")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--idle-rpm", type=float, help="idle speed for the idle-shake analysis")
    p.add_argument("--cylinders", type=int, default=6, help="cylinders of the four-stroke engine (default 6)")
    p.add_argument("--torque-amplitude", default="100", help="N*m, one value or one per harmonic (default 100)")
    p.add_argument("--harmonics", type=int, default=3, help="harmonics of the firing frequency (default 3)")
    p.set_defaults(func=_cmd_frf)

    p = sub.add_parser("batch", help="many inputs and design studies, locally or on a Dask cluster (exit 1 if a case failed)")
    p.add_argument("inputs", nargs="*", help="input files or globs (legacy and TOML mixed)")
    p.add_argument("--study", action="append", help="design-study TOML file (DOE / Monte Carlo); repeatable")
    p.add_argument("-o", "--output", required=True, help="results folder")
    p.add_argument("--verify", action="store_true", help="also run the MuJoCo cross-validation per case")
    p.add_argument("--frf", action="store_true", help="with --verify: also the forced-response check per case")
    p.add_argument("--animate", action="store_true", help="also write the mode videos per case")
    _add_sim_options(p)
    p.add_argument("--rtol", type=float, default=1e-3, help="with --verify: pass threshold (default 1e-3)")
    p.add_argument("--ratio", type=float, default=DEFAULT_STATIC_RATIO)
    p.add_argument("--resume", action="store_true", help="skip the cases already in results.jsonl")
    p.add_argument("--scheduler", help="tcp://HOST:8786 (a Dask scheduler) or local:N (a local Dask cluster)")
    p.add_argument("--workers", type=int, help="local process pool size (default: all cores)")
    p.add_argument("--gl", choices=("auto", "egl", "osmesa"), default="auto", help="GL backend for --animate")
    p.set_defaults(func=_cmd_batch)

    p = sub.add_parser("sensitivity", help="analytic derivatives of the frequencies and KE shares by each parameter")
    _add_input(p)
    p.add_argument("--parameters", nargs="+", action="extend", metavar="PATTERN",
                   help="fnmatch globs over scalar parameter names, e.g. 'mount1.*' '*.rates.*' engine.mass "
                        "(default: every mount rate, position and angle, every body's mass and inertia)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the tables")
    p.add_argument("--plot", metavar="FILE", help="heat map of the normalized sensitivities (.png or .svg)")
    p.add_argument("--ratio", type=float, default=DEFAULT_STATIC_RATIO,
                   help=f"dynamic/static stiffness ratio of the static deflection (default {DEFAULT_STATIC_RATIO})")
    p.add_argument("--damped", action="store_true",
                   help="also the damped frequencies and damping ratios (viscous and structural damping)")
    p.set_defaults(func=_cmd_sensitivity)

    p = sub.add_parser("optimize", help="find the best mount layout of a design file (exit 0 feasible, "
                                        "1 none found or --verify failed, 2 bad input)")
    _add_input(p)
    p.add_argument("--design", required=True, help="design file (TOML): [[variables]], [[constraints]], [objective]")
    p.add_argument("-o", "--output", required=True,
                   help="optimized design, an ordinary engsim TOML input in the input's units (*.toml)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the before/after report")
    p.add_argument("--seed", type=int, default=0, help="seed of the global phase (default 0; reproducible)")
    p.add_argument("--method", choices=("auto", "local", "global"), default="auto",
                   help="auto: differential evolution then SLSQP polish (default); global: the first only; "
                        "local: the polish from the input design only")
    p.add_argument("--verify", action="store_true",
                   help="run the optimized design through engsim verify (MuJoCo); exit 1 if it fails")
    p.add_argument("--plot", metavar="FILE", help="convergence plot (.png or .svg)")
    p.add_argument("--tolerance", metavar="rates=P%",
                   help="evaluate the optimum with every mount rate +-P %%: all corners (2^n up to 12 rates, else "
                        "a seeded sample) and a Monte Carlo sample; report the share meeting every constraint")
    p.set_defaults(func=_cmd_optimize)

    p = sub.add_parser("animate", help="MP4 animation of a mode (or all 6n), rendered offscreen")
    _add_input(p)
    p.add_argument("--mode", default="all",
                   help="1..6n for n bodies, or all (default all: mode1.mp4 ... + all-modes.mp4 in a folder)")
    _add_render_options(p, video=True)
    p.set_defaults(func=_cmd_animate)

    p = sub.add_parser("picture", help="PNG still: elastic and torque axes (--axes) or a mode's extreme poses (--mode N)")
    _add_input(p)
    p.add_argument("--axes", action="store_true", help="draw the elastic axes and the torque roll axis")
    p.add_argument("--mode", type=int, help="draw mode N's two extreme poses over the rest pose")
    _add_render_options(p, video=False)
    p.set_defaults(func=_cmd_picture)
    return top


def main(argv=None) -> int:
    """Run the CLI; returns the exit code."""
    caught = []
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            parser = _build_parser()
            args = parser.parse_args(argv)
            if args.version:
                from engsim import __version__
                print(f"engsim {__version__}")
                return 0
            if not getattr(args, "func", None):
                parser.print_help(sys.stderr)
                return 2
            code = args.func(args)
        except _UsageError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        except InputError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        except SimulationError as exc:  # a check (a simulation) that could not be completed: not bad input
            text = " ".join(str(exc).split())
            if "could not be completed" not in text:
                text = f"{getattr(args, 'command', 'engsim')} could not be completed: {text}"
            print(f"error: {text}", file=sys.stderr)
            return 1
        except EngsimError as exc:
            print(f"error: {' '.join(str(exc).split())}", file=sys.stderr)
            return 2
        except OSError as exc:
            print(f"error: {exc.filename or ''}: {exc.strerror or exc}", file=sys.stderr)
            return 2
        finally:
            for w in caught:
                print(f"warning: {w.message}", file=sys.stderr)
    return code


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
