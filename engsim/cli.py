"""Command line interface: ``engsim <command> ...``. The only module that prints.

Exit codes: 0 success; 1 a check failed or could not be completed (``verify``: a
failed check, or a run that diverged, a blind identification short of modes,
overdamped modes; the message says which and why); 2 bad input or usage only
(including a request beyond a cost limit, which names the option and the limit).
"""

from __future__ import annotations

import argparse
import json
import re
import sys
import time
import warnings
from pathlib import Path

import numpy as np

from engsim.errors import EngsimError, InputError, SimulationError
from engsim.report.jsonout import to_json

__all__ = ["main"]


class _UsageError(Exception):
    pass


class _Parser(argparse.ArgumentParser):
    def __init__(self, *args, **kwargs):
        # no abbreviated options: `frf --plot f.png` is an unknown option, not --plots (a folder named f.png)
        kwargs.setdefault("allow_abbrev", False)
        super().__init__(*args, **kwargs)

    def error(self, message):  # one line, exit code 2
        raise _UsageError(f"{self.prog}: {message}")


def _add_case(p):
    p.add_argument("--case", metavar="NAME", default=None,
                   help="work at the operating point of this load case ([[load_cases]]; engsim static): the "
                        "tangent model there")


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
        from engsim.io.atomic import write_text_atomic
        write_text_atomic(output, text)
    else:
        sys.stdout.write(text)


def _cmd_solve(args) -> int:
    from engsim.report.text import format_text, to_dict
    from engsim.analysis.solution import solve
    from engsim.errors import OptionError
    from engsim.io.limits import RATIO_MAX, RATIO_MIN
    if args.ratio is not None and not RATIO_MIN <= args.ratio <= RATIO_MAX:
        raise _UsageError(f"--ratio must be positive, between {RATIO_MIN:g} and {RATIO_MAX:g} (the dynamic/static "
                          f"stiffness ratio, 1 to 3 for real mounts; engsim.io.limits.RATIO_MIN/MAX), got {args.ratio}")
    from engsim.analysis.frf import parse_axis
    crank = None if args.crank_axis is None else parse_axis(args.crank_axis, "--crank-axis")
    progress = _Progress("solve")  # quiet unless a stage starts after 2 s (a file of many thousand mounts)
    system = _load(args)
    progress(1, 3, "solving")
    if args.case:  # the operating point's tangent model (issue 11)
        from engsim.analysis.operating_point import solve_at
        sol, _ = solve_at(system, args.case, ratio=args.ratio, crank_axis=crank)
    else:
        sol = solve(system, ratio=args.ratio, crank_axis=crank)
    progress(2, 3, "the report")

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
        _emit(format_text(sol, normalization=args.normalization, ke_mass=args.ke_mass, units=args.units), args.output)
    progress(3, 3, "done")
    progress.close()
    if args.output:
        _wrote([args.output])
    return 0


def _at_case(args, system):
    """``--case NAME`` of frf, optimize: the linear model at that load case's operating point (issue 11): the
    tangent system with the preload's stiffness (its K is the whole dynamic tangent, as solve --case's)."""
    if not getattr(args, "case", None):
        return system
    from engsim.analysis.operating_point import case_system
    return case_system(system, args.case, ratio=getattr(args, "ratio", None))


def _cmd_static(args) -> int:
    from engsim.analysis.operating_point import equilibrium
    from engsim.report import static as report
    from engsim.io.limits import RATIO_MAX, RATIO_MIN
    if args.ratio is not None and not RATIO_MIN <= args.ratio <= RATIO_MAX:
        raise _UsageError(f"--ratio must be between {RATIO_MIN:g} and {RATIO_MAX:g} (the dynamic/static stiffness "
                          f"ratio), got {args.ratio}")
    system = _load(args)
    if args.case:
        cases = [system.load_case(args.case)]
    else:
        cases = list(system.load_cases)
        if not cases:
            raise _UsageError(f"{_input_path(args)}: no [[load_cases]] in the input; add one (README: "
                              "'Operating points') or give --case")
    progress = _Progress("static") if len(cases) > 1 else None
    ops = []
    try:
        for i, c in enumerate(cases):
            if progress:
                progress(i, len(cases), c.name)
            ops.append(equilibrium(system, c, ratio=args.ratio))
        if progress:
            progress(len(cases), len(cases), "done")
    finally:
        if progress:
            progress.close()
    if args.json:
        try:
            text = json.dumps(report.to_dict(ops), indent=1, allow_nan=False) + "\n"
        except ValueError:  # exit 0 never prints NaN or Infinity
            from engsim.errors import OptionError
            raise OptionError("static: a result is not a finite number: the model is beyond what double precision "
                              "resolves (ranges: engsim.io.limits); check the input's magnitudes") from None
    else:
        text = report.format_text(ops)
    _emit(text, args.output)
    if args.output:
        _wrote([args.output])
    bad = [op.case.name for op in ops if not op.converged]
    if bad:
        print(f"error: static: load case(s) {', '.join(bad)} did not converge (see iterations, load_reached)",
              file=sys.stderr)
        return 1
    return 0


def _cmd_convert(args) -> int:
    from engsim.io import input_format, write_input
    from engsim.io.spreadsheet import TABLE_SUFFIXES, system_from_table
    from engsim.io.toml_input import write_toml
    table = args.input and not args.example and Path(args.input).suffix.lower() in TABLE_SUFFIXES
    if table:  # a mount table (CSV, XLSX) + the engine file -> engsim TOML
        if not args.engine:
            raise _UsageError(f"convert {args.input}: a mount table needs --engine ENGINE.toml (the [engine] "
                              "table and top-level keys, without [[mounts]])")
        system, units = system_from_table(args.input, args.engine, units=args.units, sheet=args.sheet)
    else:
        if args.engine or args.sheet:
            raise _UsageError("--engine and --sheet go with a mount table (.csv or .xlsx) input")
        system, units = _load(args), args.units or "SI"
    fmt = args.to or input_format(args.output)
    if fmt != "toml":  # what the legacy format cannot hold is refused (exit 2), never dropped
        from engsim.errors import ModelError, OptionError
        from engsim.io.legacy import check_legacy
        try:
            check_legacy(system)
        except (ModelError, OptionError) as exc:
            raise _UsageError(f"convert -o {args.output}: {' '.join(str(exc).split())}") from None
    if fmt == "toml":
        write_toml(system, args.output, units=units)
    else:
        write_input(system, args.output, "legacy")
    if table:
        _wrote([args.output])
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
    from engsim.io.atomic import write_text_atomic
    from engsim.sim.spec import build_spec, to_xml
    system = _load(args)
    curves = system.has_curves and args.mounts == "tendon"  # the curves as tendon stacks
    # issue 12: hydraulic / Maxwell axes as their lumped models (fluid mass on a slide joint, ...), exactly
    dynamic = system.has_dynamic and args.mounts == "tendon" and not (curves or args.gravity)
    if system.has_dynamic:
        from engsim.sim.hydro import lumped_axes, table_axes
        for m, a in table_axes(system):
            sys.stderr.write(f"mjcf: {m}.{a} has a measured table, which is not a time-domain model: written at its "
                             "reference rate (engsim fit-mount fits a lumped model to it)\n")
        if lumped_axes(system) and not dynamic:
            sys.stderr.write("mjcf: the hydraulic/Maxwell axes are written at their reference rates (their lumped "
                             "models are built on the tendon backend without curves or --gravity)\n")
    spec = build_spec(system, mounts=args.mounts, gravity=args.gravity, geometry=_geometry(args),
                      timestep=args.timestep, integrator=args.integrator, curves=curves, dynamic=dynamic)
    spec.compile()  # fail before writing anything
    write_text_atomic(args.output, to_xml(spec))
    _wrote([args.output])
    return 0


class _Progress:
    """Progress of a long command on stderr: nothing for the first ~2 s (quick
    commands stay quiet), then a bar redrawn in place on a terminal, or
    otherwise one line per new stage and, within a long stage, one every
    :attr:`LINE_EVERY_S` (a CI log is never silent for long).  Called as
    ``progress(done, total, stage)``."""

    DELAY_S = 2.0
    LINE_EVERY_S = 5.0

    def __init__(self, what: str, stream=None):
        self.what = what
        self.stream = stream or sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.t0 = time.perf_counter()
        self.last_draw = 0.0
        self.last_stage = None
        self.shown = False

    def __call__(self, done: int, total: int, stage: str = "", note: str = ""):
        """``note``: shown with the count (failures, a rate) without making a new stage."""
        now = time.perf_counter()
        if now - self.t0 < self.DELAY_S:
            return
        text = f"{stage} {note}".strip()
        if self.tty:
            if done < total and now - self.last_draw < 0.1:
                return
            width = 30
            fill = int(round(width * done / max(total, 1)))
            self.stream.write(f"\r{self.what} [{'#' * fill}{'.' * (width - fill)}] {done}/{total} {text:<24}")
        elif stage != self.last_stage or now - self.last_draw >= self.LINE_EVERY_S or (done == total and self.shown):
            self.stream.write(f"{self.what}: {done}/{total} {text} ({now - self.t0:.0f} s)\n")
        else:
            return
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
    ratio = args.ratio  # None: the model's own (a mount's, else the file's, else 1.4), as every command
    if args.case:
        system.load_case(args.case)  # an unknown case is bad input (exit 2) before any run
    if args.fit_tables and not args.frf:
        raise _UsageError("--fit-tables: only with --frf (it replaces each measured table by a fitted lumped model "
                          "for the MuJoCo sine dwell)")
    options = VerifyOptions(mounts=args.mounts, rtol=args.rtol, timestep=args.timestep, integrator=args.integrator,
                            ratio=ratio, frf=args.frf, frf_excitation=args.excite, case=args.case,
                            fit_tables=args.fit_tables, mjcf=args.mjcf)
    progress = _Progress("verify")
    try:
        result = verify(system, options, progress=progress)
    finally:
        progress.close()
    if args.json:
        doc = result.to_dict()
        for warning in doc["versions"]["warnings"]:  # the text report carries them; JSON readers see them here
            print(f"warning: {warning}", file=sys.stderr)
        sys.stdout.write(to_json(doc))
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


def _cmd_transient(args) -> int:
    from engsim.io.event import read_event
    system = _load(args)
    event = read_event(args.event, case_names=system.load_case_names)
    out = Path(args.output)
    if (out.exists() and not out.is_dir()) or out.suffix.lower() in _MEDIA_SUFFIXES + (".csv", ".json"):
        raise _UsageError(f"-o {args.output}: transient writes a CSV, a JSON summary, plots (and --video an MP4), so it "
                          f"needs a folder (e.g. -o {out.with_suffix('')}/)")
    for name, value in (("--slow-motion", args.slow_motion), ("--exaggeration", args.exaggeration)):
        if not (np.isfinite(value) and value > 0):
            raise _UsageError(f"{name} must be positive, got {value}")
    render_options = None
    if args.video:  # the GL backend is chosen before mujoco is imported
        from engsim.render.gl import select_gl
        select_gl(args.gl)
        from engsim.render.video import RenderOptions
        width, height = args.width, args.height
        if args.resolution:
            try:
                width, height = (int(v) for v in args.resolution.lower().split("x"))
            except ValueError:
                raise _UsageError(f"--resolution: expected WIDTHxHEIGHT such as 1280x720, got {args.resolution!r}") from None
        render_options = RenderOptions(width=width, height=height, fps=args.fps, view=tuple(args.view))
    from engsim.report import transient as report
    from engsim.sim.transient import TransientOptions, prepare_event, _run
    options = TransientOptions(timestep=args.timestep, integrator=args.integrator, ratio=args.ratio)
    prep = prepare_event(system, event, options)  # every option and cost check before the run
    progress = _Progress("transient")
    try:
        result = _run(prep, progress)
        written = report.write_outputs(result, out)
        if args.video:
            from engsim.render.transient import animate_transient
            written.append(animate_transient(result, out / f"{event.name}.mp4", geometry=_geometry(args),
                                             options=render_options, slow_motion=args.slow_motion,
                                             exaggeration=args.exaggeration, progress=progress))
    finally:
        progress.close()
    sys.stdout.write(report.to_json(result) if args.json else report.format_text(result))
    _wrote(written)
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


def _cmd_interactive(args) -> int:
    """ENGSIM's dialogue (engsim.interactive): exit 0 after QU or the end of input, 130 after Ctrl-C."""
    from engsim import interactive
    path = None
    if args.input or args.example:
        path = _input_path(args)
        with warnings.catch_warnings():  # read once to fail at once (exit 2); the dialogue shows the warnings
            warnings.simplefilter("ignore")
            _load(args)
    if args.transcript and Path(args.transcript).is_dir():
        raise _UsageError(f"--transcript {args.transcript} is a folder; give a file name")
    geometry = args.geometry
    if geometry is None and args.example:
        from engsim.examples import example_path
        geometry = example_path(args.example, "geometry")
    if geometry is not None:
        from engsim.io import read_geoeng
        read_geoeng(geometry)  # a bad wireframe is bad input: exit 2 before the dialogue starts
    return interactive.run(path, transcript=args.transcript, geometry=geometry)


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
    from engsim.io.atomic import write_text_atomic
    from engsim.report import frf as frf_report
    from engsim.report import plots
    system = _at_case(args, _load(args))
    if args.crank_axis is not None:  # as solve --crank-axis: replaces the file's crank_axis
        import dataclasses
        crank = _option("--crank-axis", lambda: frf.parse_axis(args.crank_axis, "--crank-axis"))
        system = dataclasses.replace(system, crank_axis=tuple(float(v) for v in crank))
    exc = _option("--excite", lambda: frf.parse_excitation(args.excite, system))
    points = [_option("--point", lambda p=p: frf.parse_point(p, system)) for p in (args.point or [])]
    freqs = frf.frequency_grid(args.fmin, args.fmax, df=args.df, n=args.n, system=system, n_points=len(points))
    body = args.body or system.body.name
    if body not in system.body_names:
        raise OptionError(f"--body {body!r}: bodies are {', '.join(system.body_names)}")
    resp = frf.frequency_response(system, exc, freqs, points=points, method=args.method, damping=args.damping)
    dyn = _frf_dynamic(system, args.damping) if system.has_dynamic else None  # issue 12
    cm = frf.damped_modes(system, args.damping) if dyn is None else None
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
            plots.plot_mount_forces(resp, None, sol.frequencies_hz, out / f"mount-forces{ext}")
            plots.plot_ke_heatmap(sol, out / f"kinetic-energy{ext}")
            written += [out / f"mount-forces{ext}", out / f"kinetic-energy{ext}"]
            if system.n_bodies > 1:
                plots.plot_ke_heatmap(sol, out / f"kinetic-energy-bodies{ext}", by_body=True)
                written.append(out / f"kinetic-energy-bodies{ext}")
            plots.plot_frequency_map(sol, out / f"frequency-map{ext}", firing_hz=idle.firing_hz if idle else None)
            written.append(out / f"frequency-map{ext}")
    if args.csv:
        write_text_atomic(args.csv, frf_report.to_csv(resp, units=args.units))
        written.append(args.csv)
    if args.json:
        out = frf_report.to_dict(resp, cm, idle)
        if dyn is not None:
            out["dynamic_mounts"] = dyn[0]
        sys.stdout.write(to_json(out))
    else:
        sys.stdout.write(frf_report.format_text(resp, cm, idle, units=args.units))
        if dyn is not None:
            sys.stdout.write("\n" + dyn[1])
    if written:
        _wrote(written)
    return 0


def _frf_dynamic(system, damping):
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
    text += [f"   {a.label}: {rep._model_line(a.model)}" for a in axes]
    if any(isinstance(a.model, StiffnessTable) for a in axes):
        text.append("   complex modes: none (a measured table is not a time-domain model; engsim fit-mount fits one)")
    else:
        em = ds.enlarged_modes(system, damping)
        out["enlarged_modes"] = rep.enlarged_modes_to_dict(em)
        text += [""] + rep.format_enlarged_modes(em)
    text += [""] + rep.format_effective(eff)
    return out, "\n".join(text) + "\n"


def _cmd_dynamic_stiffness(args) -> int:
    from engsim.analysis import dynamic_stiffness as ds
    from engsim.analysis import frf
    from engsim.errors import OptionError
    from engsim.io.atomic import write_text_atomic
    from engsim.report import dynamic_stiffness as rep
    system = _load(args)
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
    wrote = []
    if args.output:
        wrote.append(rep.plot_curve(curve, args.output))
    if args.csv:
        write_text_atomic(args.csv, rep.curve_to_csv(curve))
        wrote.append(args.csv)
    if args.json:
        sys.stdout.write(to_json(rep.curve_to_dict(curve, eff)))
    else:
        sys.stdout.write(rep.format_curve(curve, eff))
    if wrote:
        _wrote(wrote)
    return 0


def _cmd_fit_mount(args) -> int:
    from engsim.analysis import dynamic_stiffness as ds
    from engsim.io.stiffness_table import read_stiffness_table
    from engsim.report import dynamic_stiffness as rep
    table = read_stiffness_table(args.table)
    fit = ds.fit_mount(table, args.model)
    if args.json:
        sys.stdout.write(to_json(rep.fit_to_dict(fit)))
    else:
        sys.stdout.write(rep.format_fit(fit))
    return 0


def _keep_freed_memory():
    """glibc's malloc: keep freed blocks up to 64 MiB for reuse instead of handing them back to the system.

    A 100,000-case study works through ~300 MB of numpy temporaries in 16,384-case chunks; given back,
    each chunk's come back as fresh pages (measured: 130,000 page faults, 0.3 s of system time; kept,
    half of them, and 0.04 to 0.08 s less for the whole run).  The process keeps at most 256 MiB it
    does not use.  Linux (glibc) only; elsewhere nothing changes.
    """
    import ctypes
    try:
        mallopt = ctypes.CDLL("libc.so.6").mallopt
    except (OSError, AttributeError):
        return
    m_trim_threshold, m_mmap_threshold = -1, -3  # <malloc.h>
    mallopt(m_mmap_threshold, 64 << 20)
    mallopt(m_trim_threshold, 256 << 20)


def _cmd_batch(args) -> int:
    import glob
    from engsim.studies import batch
    _keep_freed_memory()  # the command's process: a library call leaves malloc as it is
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
    _check_batch_report(args)
    if args.animate:
        from engsim.render.gl import select_gl
        select_gl(args.gl)
    executor = batch.make_executor(args.scheduler, args.workers)
    bar = _Progress("batch")

    def progress(done, failed, total, rate):
        bar(done, total, "cases", f"({failed} failed, {rate:.3g} cases/s)")

    vopts = None
    if args.verify:
        from engsim.sim.verify import VerifyOptions
        vopts = VerifyOptions(mounts=args.mounts, rtol=args.rtol, timestep=args.timestep, integrator=args.integrator,
                              ratio=args.ratio,  # as verify's: None is each file's own
                              frf=args.frf, frf_excitation="torque:crank")  # about each file's crank_axis
    options = batch.BatchOptions(ratio=args.ratio, verify=vopts, animate=args.animate, case=args.case)
    if args.case:  # an unknown case is bad usage: checked on the studies' systems and the first file
        from engsim.io import read_input
        for system in [st.system(0) for st in studies] + ([read_input(files[0])] if files and Path(files[0]).is_file() else []):
            system.load_case(args.case)
    try:
        summary = batch.run_batch(args.output, files=files, studies=studies, options=options, executor=executor,
                                  resume=args.resume, progress=progress)
    finally:
        executor.close()
        bar.close()
    o = [f"batch: {summary.total} cases, {summary.done} run, {summary.skipped} already done, {summary.failed} failed, "
         f"{summary.seconds:.1f} s -> {args.output}/results.jsonl, summary.csv, "
         + ("summary.parquet, " if (Path(args.output) / "summary.parquet").is_file() else "") + "summary.json", ""]
    if summary.stats:
        o.append(f"{'mode':>6} {'min Hz':>9} {'p5':>9} {'median':>9} {'p95':>9} {'max Hz':>9}")
        for name, st in summary.stats.items():
            o.append(f"{name[4:-3]:>6} {st['min']:9.3f} {st['p5']:9.3f} {st['median']:9.3f} {st['p95']:9.3f} {st['max']:9.3f}")
    for name, share in summary.targets.items():
        val = share["all_modes"] if isinstance(share, dict) else share
        o.append(f"target {name}: {val * 100:.1f} % of cases")
    sys.stdout.write("\n".join(o) + "\n")
    if args.report:
        _batch_report(args, files, studies, options)
    return 1 if summary.failed else 0


#: Summary columns ``--report-sort`` can rank by (f1_hz, mode3_dominant_ke_percent, static_z, ...).
_REPORT_SORT = re.compile(r"min_dominant_ke_percent|f\d+_hz|mode\d+_dominant_ke_percent|"
                          r"static_(x|y|z|thetax|thetay|thetaz)|verify_max_rel_error")


def _check_batch_report(args):
    """``--report``'s options, checked before the batch runs."""
    if not args.report and (args.report_cases or args.report_sort or args.report_worst):
        raise _UsageError("--report-cases, --report-sort and --report-worst need --report")
    if args.report_sort and not _REPORT_SORT.fullmatch(args.report_sort):
        raise _UsageError(f"--report-sort {args.report_sort!r}: expected a numeric summary column: "
                          "min_dominant_ke_percent (default), f<N>_hz, mode<N>_dominant_ke_percent, "
                          "static_x .. static_thetaz or verify_max_rel_error")
    if args.report_cases is not None and args.report_cases < 0:
        raise _UsageError(f"--report-cases must be >= 0, got {args.report_cases}")
    if args.report_cases:
        _select_report_gl(args)  # the case reports' axes picture


def _batch_report(args, files, studies, options):
    """``engsim batch --report``: index.html over the batch, and the N worst cases' design reports."""
    import hashlib
    from engsim.report import html
    from engsim.studies import batch
    out = Path(args.output)
    sort = args.report_sort or html.DEFAULT_SORT
    worst = args.report_worst or ("high" if sort.startswith(("verify_", "static_")) else "low")
    written, links = [], []
    n = args.report_cases or 0
    if n:
        keys = html.ranked_keys(out, sort=sort, worst=worst)[:n]
        cases = batch.case_systems(out, files=files, studies=studies, options=options)
        ropts = html.ReportOptions(ratio=args.ratio, verify=options.verify, case=getattr(options, "case", None),
                                   excitations=("torque:crank",))  # about each file's crank_axis
        progress = _Progress("report")
        try:
            for i, key in enumerate(keys):
                load, source, label = cases[key]
                progress(i, len(keys), label)
                src = Path(source)
                digest = hashlib.sha256(src.read_bytes()).hexdigest() if src.is_file() else ""
                name = src.name if label == src.name else f"{src.name}, case {label}"
                prov = html.Provenance(version=_version(), input_name=name, input_sha256=digest,
                                       date=time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime()),
                                       command=_command_line(args))
                path = out / "reports" / f"{key}.html"
                html.write_report(load(), path, options=ropts, prov=prov)
                written.append(path)
                links.append((key, f"reports/{key}.html"))
            progress(len(keys), len(keys), "done")
        finally:
            progress.close()
    index = html.write_batch_index(out, sort=sort, worst=worst, case_reports=links, command=_command_line(args),
                                   title=f"engsim batch: {out.name}")
    written.append(index.path)
    sys.stderr.write(f"batch report: {index.rows} of {index.cases} cases in the index, ranked by {sort} "
                     f"({'highest' if worst == 'high' else 'lowest'} worst); {len(links)} case reports\n")
    _wrote(written)


def _version() -> str:
    from engsim.util.version import ENGSIM_VERSION as __version__
    return __version__


def _cmd_sensitivity(args) -> int:
    from engsim.analysis.sensitivity import select_parameters, sensitivities
    from engsim.io import input_units
    from engsim.parameters import ParameterSet
    from engsim.report import sensitivity as report
    if args.ratio is not None and not args.ratio > 0:
        raise _UsageError(f"--ratio must be positive, got {args.ratio}")
    if args.plot:
        report.check_plot_path(args.plot)  # before any work
    path = _input_path(args)
    system = _load(args)
    ps = ParameterSet(system, select_parameters(system, args.parameters), units=input_units(path))
    sens = sensitivities(system, ps, ratio=args.ratio, damped=args.damped)
    written = [report.plot_sensitivities(sens, ps, args.plot, title=system.title)] if args.plot else []
    if args.json:
        sys.stdout.write(to_json(report.to_dict(sens, ps)))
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
    system = _at_case(args, _load(args))
    if args.case:
        sys.stderr.write(f"optimize --case {args.case}: optimizing the linear model at that operating point "
                         "(deflected geometry, rates = dynamic tangent rates, plus the preload's geometric stiffness, "
                         "so the start has engsim static's frequencies); held fixed as the variables change: the "
                         "equilibrium (not re-solved) and the preload stiffness, so the gradients are exact for that "
                         "model, without the equilibrium's own shift; the file written holds the tangent model's "
                         "mounts only (a TOML file cannot carry the preload stiffness)\n")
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
        checked = result.system
        if checked.preload_stiffness is not None:  # --case: MuJoCo checks the file written (the mounts)
            import dataclasses
            checked = dataclasses.replace(checked, preload_stiffness=None)
            sys.stderr.write("optimize --case --verify: MuJoCo checks the design as written (its mounts, without "
                             "the preload stiffness); engsim verify --case checks an operating point\n")
        verified, failures = _verify_written(checked)
    if args.json:
        sys.stdout.write(to_json(report.to_dict(result, verified=verified, robustness=robust)))
    else:
        sys.stdout.write(report.format_text(result, verified=verified, verify_failures=failures, robustness=robust))
    _wrote(written)
    return 0 if result.feasible and verified is not False else 1


def _verify_written(system) -> tuple:
    """``engsim verify`` of a model a command wrote (optimize, calibrate --verify), with progress:
    ``(passed, failures)``."""
    from engsim.sim.verify import verify
    progress = _Progress("verify")
    try:
        check = verify(system, progress=progress)
    finally:
        progress.close()
    return bool(check.passed), tuple(check.to_dict().get("failures", ()))


def _command_line(args) -> str:
    """The exact command line, for a report's header (``engsim`` and the arguments, shell-quoted)."""
    import shlex
    return "engsim " + shlex.join(getattr(args, "argv", None) or [])


def _report_options(args, system, path):
    """ReportOptions from ``engsim report``'s flags (every check before any work)."""
    from engsim.analysis import frf
    from engsim.report.html import ReportOptions
    if args.ratio is not None and not args.ratio > 0:
        raise _UsageError(f"--ratio must be positive, got {args.ratio}")
    excitations = tuple(args.frf or ("torque:crank",))  # about the file's crank_axis
    for e in excitations:
        _option("--frf", lambda e=e: frf.parse_excitation(e, system))
    _option("--fmin/--fmax", lambda: frf.frequency_grid(args.fmin, args.fmax, n=args.n, system=system))
    try:
        amps = tuple(float(v) for v in args.torque_amplitude.split(","))
    except ValueError:
        raise _UsageError(f"--torque-amplitude: expected N*m values 'A' or 'A1,A2,...', "
                          f"got {args.torque_amplitude!r}") from None
    if args.idle_rpm is not None:
        _option("--idle-rpm", lambda: frf.idle_shake(system, rpm=args.idle_rpm, cylinders=args.cylinders,
                                                      amplitude=amps[0] if len(amps) == 1 else list(amps),
                                                      harmonics=args.harmonics, damping=args.damping))
    design = None
    if args.design:
        from engsim.io import input_units
        from engsim.studies.optimize import read_design
        design = read_design(args.design, system, units=input_units(path))
    vopts = None
    if args.verify:
        from engsim.sim.verify import VerifyOptions
        if not args.rtol > 0:
            raise _UsageError(f"--rtol must be positive, got {args.rtol}")
        ratio = args.ratio  # as engsim verify chooses it: None is the model's own
        vopts = VerifyOptions(mounts=args.mounts, rtol=args.rtol, timestep=args.timestep, integrator=args.integrator,
                              ratio=ratio, case=args.case)
    return ReportOptions(ratio=args.ratio, excitations=excitations, fmin=args.fmin, fmax=args.fmax,
                         n_frequencies=args.n, damping=args.damping, idle_rpm=args.idle_rpm,
                         cylinders=args.cylinders, harmonics=args.harmonics, torque_amplitude=amps,
                         picture=not args.no_picture, verify=vopts, videos=args.videos, webm=args.webm,
                         geometry=_geometry(args), design=design, case=args.case)


def _select_report_gl(args):
    from engsim.render.gl import GLError, select_gl
    try:
        select_gl(args.gl)
    except GLError as exc:
        raise GLError(f"{exc} (or give engsim report --no-picture and leave out --videos: a page without the "
                      "axes picture and the videos needs no OpenGL)") from None


def _cmd_report(args) -> int:
    from engsim.report import html
    if Path(args.output).suffix.lower() not in (".html", ".htm"):
        raise _UsageError(f"-o {args.output}: the report is one HTML page; name it *.html")
    path = _input_path(args)
    system = _load(args)
    if args.case:
        system.load_case(args.case)  # an unknown case is bad input (exit 2) before any work
    if not args.no_picture or args.videos:
        _select_report_gl(args)  # before anything imports mujoco (--verify's options do)
    options = _report_options(args, system, path)
    includes = [html.read_include(p) for p in args.include or []]
    prov = html.provenance(path, _command_line(args))
    progress = _Progress("report")
    try:
        result = html.write_report(system, args.output, options=options, prov=prov, includes=includes,
                                   progress=progress)
    finally:
        progress.close()
    size = f"{result.bytes / 2**20:.2f} MiB" if result.bytes >= 2**20 else f"{result.bytes / 1024:.0f} KiB"
    videos = f", {result.video_bytes / 2**20:.2f} MiB of it videos" if result.video_bytes else ""
    sys.stderr.write(f"report: {len(result.sections)} sections, {size}{videos}"
                     + ("" if result.verified is None else
                        f"; MuJoCo verification {'passed' if result.verified else 'FAILED'}") + "\n")
    _wrote([args.output])
    return 1 if result.verified is False else 0


def _cmd_calibrate(args) -> int:
    from engsim.io import input_units
    from engsim.io.measured import read_measured
    from engsim.io.toml_input import write_toml
    from engsim.report import calibrate as report
    from engsim.studies.calibrate import calibrate
    if Path(args.output).suffix.lower() != ".toml":
        raise _UsageError(f"-o {args.output}: the calibrated model is an engsim TOML input; name it *.toml")
    if args.plot and Path(args.plot).suffix.lower() not in report.PLOT_FORMATS:
        raise _UsageError(f"--plot {args.plot}: use a .png or .svg extension")
    path = _input_path(args)
    system = _load(args)
    units = input_units(path)
    measured = read_measured(args.measured, system, units=units)  # every check before any work
    progress = _Progress("calibrate")
    try:
        result = calibrate(system, measured, progress=progress)
    finally:
        progress.close()
    write_toml(result.system, args.output, units=units)  # also when not converged or not unique: it says so
    written = [args.output]
    if args.plot:
        written.append(report.plot_calibration(result, args.plot))
    verified, failures = None, ()
    if args.verify:
        verified, failures = _verify_written(result.system)
    if args.json:
        sys.stdout.write(to_json(report.to_dict(result, verified=verified)))
    else:
        sys.stdout.write(report.format_text(result, verified=verified, verify_failures=failures))
    _wrote(written)
    return 0 if (result.converged and result.consistent and not result.underdetermined
                 and verified is not False) else 1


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


def _add_sim_options(p, *, verifying=False):
    from engsim.sim.defaults import DEFAULT_INTEGRATOR, DEFAULT_TIMESTEP, MOUNT_BACKENDS
    p.add_argument("--mounts", choices=MOUNT_BACKENDS, default="tendon",
                   help="mount model: spring-damper tendons (exact to first order) or soft connect constraints")
    if verifying:  # the verifier's own choice: 1 ms, or finer for a model whose highest mode needs it
        p.add_argument("--timestep", type=float, default=None,
                       help=f"s (default {DEFAULT_TIMESTEP}, or finer so that the highest mode has 10 steps a cycle; "
                            "with --mjcf the file's)")
        p.add_argument("--integrator", default=None, choices=("RK4", "Euler", "implicit", "implicitfast"),
                       help=f"MuJoCo integrator (default {DEFAULT_INTEGRATOR}; with --mjcf the file's)")
    else:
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
    p.add_argument("--ratio", type=float, default=None,
                   help="dynamic/static stiffness ratio for the static deflection: replaces the file's static_ratio, "
                        f"not a mount's own (default: the file's, else {DEFAULT_STATIC_RATIO})")
    p.add_argument("--normalization", choices=NORMALIZATIONS, default="largest",
                   help="mode-shape normalization of the text report (default: largest DOF = +1)")
    p.add_argument("--crank-axis", default=None,
                   help="axis of the torque for the torque roll axis and eTRA: x, y, z or 'a,b,c' in the file's "
                        "coordinates (default: the file's crank_axis, else y)")
    p.add_argument("--units", choices=("SI", "mm"), default="SI",
                   help="units of the text report: SI (m, N/m, kg*m^2) or mm (mm, N/mm, N*mm/rad, kg*mm^2); "
                        "--json is always SI")
    p.add_argument("--ke-mass", choices=("full", "diagonal"), default="full",
                   help="kinetic-energy table of the text report: full mass matrix (default) or its diagonal only "
                        "(the JSON has both)")
    p.add_argument("-o", "--output", help="write the report to this file instead of stdout")
    _add_case(p)
    p.set_defaults(func=_cmd_solve)

    p = sub.add_parser("static", help="static equilibrium of each load case with the mount curves (finite "
                                      "rotations), deflections, limits used, and the tangent modes there")
    _add_input(p)
    p.add_argument("--case", metavar="NAME", help="only this load case (default: every [[load_cases]] table)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the text report")
    p.add_argument("--ratio", type=float, default=None,
                   help="dynamic/static stiffness ratio where neither the mount nor the file gives one: the linear "
                        f"static rate of an axis without a curve and the dynamic tangent (default {DEFAULT_STATIC_RATIO})")
    p.add_argument("-o", "--output", help="write the report to this file instead of stdout")
    p.set_defaults(func=_cmd_static)

    p = sub.add_parser("convert", help="convert between ENGSIM legacy input and engsim TOML; a mount table "
                                       "(.csv, .xlsx) with --engine to engsim TOML")
    _add_input(p)
    p.add_argument("-o", "--output", required=True, help="output file (*.toml for TOML, anything else legacy)")
    p.add_argument("--to", choices=("toml", "legacy"), help="output format (default: from the extension)")
    p.add_argument("--units", choices=("SI", "mm"), default=None,
                   help="unit system of TOML output (default SI); for a mount table also the table's units when "
                        "it has no units row (default: the units row's, else SI)")
    p.add_argument("--engine", metavar="ENGINE.toml",
                   help="with a mount table (.csv, .xlsx): the engine file ([engine], up, crank_axis, ...; "
                        "no [[mounts]])")
    p.add_argument("--sheet", help="with an .xlsx mount table: the sheet (default: the first)")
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
    _add_sim_options(p, verifying=True)
    p.add_argument("--rtol", type=float, default=1e-3, help="pass threshold on relative frequency error (default 1e-3)")
    p.add_argument("--ratio", type=float, default=None,
                   help="dynamic/static stiffness ratio of the statics check: replaces the file's, not a mount's own "
                        f"(default: the file's, else {DEFAULT_STATIC_RATIO}), as engsim solve")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--frf", action="store_true",
                   help="also check the forced response (harmonic MuJoCo runs vs the analytic FRF, viscous damping)")
    p.add_argument("--excite", default="torque:crank",
                   help="load of the --frf check (default torque:crank: about the file's crank_axis)")
    p.add_argument("--fit-tables", choices=("maxwell", "hydraulic"), default=None,
                   help="with --frf on measured dynamic-stiffness tables (not time-domain models): check the nearest "
                        "fitted lumped model instead (engsim fit-mount's least-squares fit)")
    p.add_argument("--mjcf", metavar="FILE", default=None,
                   help="check this MuJoCo file as it is instead of generating one (the bodies, sites and tendons "
                        "engsim mjcf writes, under its names; anything else in it takes part)")
    p.add_argument("--case", metavar="NAME", default=None,
                   help="verify at the operating point of this load case instead: MuJoCo settles under it on the "
                        "static curves (vs the Newton equilibrium, 0.1%% of the largest mount force), its "
                        "linearization there (vs the static-tangent M, K to 1e-6, frequencies to 1e-4) and its "
                        "free vibration about the loaded state")
    p.set_defaults(func=_cmd_verify)
    p = sub.add_parser("frf", help="damped frequency response, transmitted mount forces, idle shake, plots")
    _add_input(p)
    p.add_argument("--excite", default="torque:crank",
                   help="unit load: torque:AXIS[@BODY] or force:AXIS[@POINT], AXIS = x, y, z, a,b,c or crank (the "
                        "crank axis); POINT = X,Y,Z (on the engine), a mount name, a body name (its C.G.) or "
                        "BODY:X,Y,Z (default torque:crank: about the file's crank_axis, else y)")
    p.add_argument("--crank-axis", default=None,
                   help="the crankshaft direction of torque:crank and the idle shake: x, y, z or 'a,b,c' in the "
                        "file's coordinates (default: the file's crank_axis, else y)")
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
    p.add_argument("--units", choices=("SI", "mm"), default="SI",
                   help="translations of the text report, CSV and plots in m (SI) or mm; --json is always SI")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--idle-rpm", type=float, help="idle speed for the idle-shake analysis")
    p.add_argument("--cylinders", type=int, default=6, help="cylinders of the four-stroke engine (default 6)")
    p.add_argument("--torque-amplitude", default="100", help="N*m, one value or one per harmonic (default 100)")
    p.add_argument("--harmonics", type=int, default=3, help="harmonics of the firing frequency (default 3)")
    _add_case(p)
    p.set_defaults(func=_cmd_frf)

    p = sub.add_parser("dynamic-stiffness", help="a frequency-dependent mount axis's |k*| and loss angle against "
                                                 "frequency (data-sheet plot), and the effective natural frequencies")
    _add_input(p)
    p.add_argument("--mount", help="the mount (its name)")
    p.add_argument("--axis", choices=("compression", "lateral", "fore_aft"), default=None,
                   help="the local axis (default: the mount's first modelled axis)")
    p.add_argument("--fmin", type=float, default=0.5, help="Hz (default 0.5)")
    p.add_argument("--fmax", type=float, default=50.0, help="Hz (default 50)")
    p.add_argument("--df", type=float, help="frequency resolution, Hz (default: 500 points)")
    p.add_argument("--n", type=int, help="number of frequencies (instead of --df)")
    p.add_argument("-o", "--output", help="two-panel plot (.png or .svg)")
    p.add_argument("--csv", help="write the curve as CSV")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=_cmd_dynamic_stiffness)

    p = sub.add_parser("fit-mount", help="fit a lumped mount model (maxwell, hydraulic) to a dynamic stiffness table "
                                         "by least squares in the complex plane")
    p.add_argument("table", help="CSV table: frequency_hz,stiffness_n_per_m,loss_angle_deg")
    p.add_argument("--model", choices=("maxwell", "hydraulic"), required=True)
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=_cmd_fit_mount)

    p = sub.add_parser("batch", help="many inputs and design studies, locally or on a Dask cluster (exit 1 if a case failed)")
    p.add_argument("inputs", nargs="*", help="input files or globs (legacy and TOML mixed)")
    p.add_argument("--study", action="append", help="design-study TOML file (DOE / Monte Carlo); repeatable")
    p.add_argument("-o", "--output", required=True, help="results folder")
    p.add_argument("--verify", action="store_true", help="also run the MuJoCo cross-validation per case")
    p.add_argument("--frf", action="store_true", help="with --verify: also the forced-response check per case")
    p.add_argument("--animate", action="store_true", help="also write the mode videos per case")
    _add_sim_options(p, verifying=True)
    p.add_argument("--rtol", type=float, default=1e-3, help="with --verify: pass threshold (default 1e-3)")
    p.add_argument("--ratio", type=float, default=None,
                   help="dynamic/static stiffness ratio of the static deflection: replaces each file's static_ratio, "
                        f"not a mount's own (default: the file's, else {DEFAULT_STATIC_RATIO}), as engsim solve")
    p.add_argument("--resume", action="store_true", help="skip the cases already in results.jsonl")
    p.add_argument("--scheduler", help="tcp://HOST:8786 (a Dask scheduler) or local:N (a local Dask cluster)")
    p.add_argument("--workers", type=int, help="local process pool size (default: all cores)")
    p.add_argument("--gl", choices=("auto", "egl", "osmesa"), default="auto", help="GL backend for --animate")
    p.add_argument("--report", action="store_true",
                   help="also write index.html over the batch (summary statistics, a sortable table of the cases)")
    p.add_argument("--report-cases", type=int, metavar="N",
                   help="with --report: a design report (reports/KEY.html) for each of the N worst cases")
    p.add_argument("--report-sort", metavar="COLUMN",
                   help="with --report: the summary column that ranks the cases (default min_dominant_ke_percent, "
                        "the worst-decoupled mode; or f1_hz, mode3_dominant_ke_percent, static_z, ...)")
    p.add_argument("--report-worst", choices=("low", "high"),
                   help="with --report: which end of --report-sort is worse (default: low; high for static_* and "
                        "verify_max_rel_error)")
    _add_case(p)
    p.set_defaults(func=_cmd_batch)

    p = sub.add_parser("sensitivity", help="analytic derivatives of the frequencies and KE shares by each parameter")
    _add_input(p)
    p.add_argument("--parameters", nargs="+", action="extend", metavar="PATTERN",
                   help="fnmatch globs over scalar parameter names, e.g. 'mount1.*' '*.rates.*' engine.mass "
                        "(default: every mount rate, position and angle, every body's mass and inertia)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the tables")
    p.add_argument("--plot", metavar="FILE", help="heat map of the normalized sensitivities (.png or .svg)")
    p.add_argument("--ratio", type=float, default=None,
                   help="dynamic/static stiffness ratio of the static deflection: replaces the file's static_ratio, "
                        f"not a mount's own (default: the file's, else {DEFAULT_STATIC_RATIO}), as engsim solve")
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
    _add_case(p)
    p.set_defaults(func=_cmd_optimize)

    p = sub.add_parser("calibrate", help="fit mount rates, inertia, ... to measured modes (exit 0 converged, unique "
                                         "and explaining the data; 1 not converged, underdetermined, chi^2 test "
                                         "failed or --verify failed; 2 bad input)")
    _add_input(p)
    p.add_argument("--measured", required=True,
                   help="measured-data file (TOML): [[modes]], [points], [[calibration.parameters]]")
    p.add_argument("-o", "--output", required=True,
                   help="calibrated model, an ordinary engsim TOML input in the input's units (*.toml)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the report")
    p.add_argument("--plot", metavar="FILE", help="measured/start/calibrated frequencies and singular values (.png or .svg)")
    p.add_argument("--verify", action="store_true",
                   help="run the calibrated model through engsim verify (MuJoCo); exit 1 if it fails")
    p.set_defaults(func=_cmd_calibrate)

    p = sub.add_parser("report", help="one self-contained HTML page of a design (tables, plots, picture; "
                                      "optionally the MuJoCo verification and mode videos)")
    _add_input(p)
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
    p.add_argument("--idle-rpm", type=float, help="idle speed for the idle-shake table (none without it)")
    p.add_argument("--cylinders", type=int, default=6, help="cylinders of the four-stroke engine (default 6)")
    p.add_argument("--torque-amplitude", default="100", help="N*m, one value or one per harmonic (default 100)")
    p.add_argument("--harmonics", type=int, default=3, help="harmonics of the firing frequency (default 3)")
    p.add_argument("--videos", action="store_true",
                   help="embed one MP4 (H.264) per mode, 640x360, 2 cycles (about 0.1-0.3 MiB each)")
    p.add_argument("--webm", action="store_true",
                   help="with --videos: also embed each video as WebM/VP9, for browsers that cannot play H.264")
    p.add_argument("--include", action="append", metavar="FILE",
                   help="JSON written by engsim optimize/static/calibrate/transient/verify --json: add its tables "
                        "and plots (not re-run); repeatable")
    p.add_argument("--design", help="design file of engsim optimize: its objective and constraints at this design")
    _add_case(p)
    p.add_argument("--ratio", type=float, default=None,
                   help=f"dynamic/static stiffness ratio (default: the file's, else {DEFAULT_STATIC_RATIO})")
    p.add_argument("--no-picture", action="store_true", help="leave out the axes picture (needs no OpenGL)")
    p.add_argument("--geometry", help="GEOENG wireframe of the picture and videos (default: the example's, else a box)")
    p.add_argument("--gl", choices=("auto", "egl", "osmesa"), default="auto", help="offscreen OpenGL backend")
    _add_sim_options(p, verifying=True)
    p.add_argument("--rtol", type=float, default=1e-3, help="with --verify: pass threshold (default 1e-3)")
    p.set_defaults(func=_cmd_report)

    p = sub.add_parser("animate", help="MP4 animation of a mode (or all 6n), rendered offscreen")
    _add_input(p)
    p.add_argument("--mode", default="all",
                   help="1..6n for n bodies, or all (default all: mode1.mp4 ... + all-modes.mp4 in a folder)")
    _add_render_options(p, video=True)
    p.set_defaults(func=_cmd_animate)

    p = sub.add_parser("transient", help="time-domain event in MuJoCo (tip-in, tip-out, step, start, shift, road "
                                         "input) on the nonlinear mount curves: histories, peaks, stops, limits")
    _add_input(p)
    p.add_argument("--event", required=True, help="event file (TOML: [event], [event.torque], optional [event.base])")
    p.add_argument("-o", "--output", required=True, help="output folder (CSV history, JSON summary, plots, MP4)")
    p.add_argument("--json", action="store_true", help="print the JSON summary instead of the text report")
    p.add_argument("--video", action="store_true", help="also write EVENT.mp4: the motion in slow motion, the "
                                                         "engine C.G.'s path drawn")
    p.add_argument("--timestep", type=float, help="s (default: the event file's, else 0.001)")
    p.add_argument("--integrator", default="RK4", choices=("RK4", "Euler", "implicit", "implicitfast"),
                   help="MuJoCo integrator (default RK4)")
    p.add_argument("--ratio", type=float, help="static ratio of the mounts without their own (default: the "
                                               "file's, else 1.4): axes without a curve run at rate / ratio")
    p.add_argument("--slow-motion", type=float, default=10.0, help="video: times slower than real time (default 10)")
    p.add_argument("--exaggeration", type=float, default=1.0, help="video: motion multiplied by (default 1, true scale)")
    p.add_argument("--fps", type=int, default=30, help="video frames per second (default 30)")
    p.add_argument("--width", type=int, default=1280, help="video pixels (default 1280)")
    p.add_argument("--height", type=int, default=720, help="video pixels (default 720)")
    p.add_argument("--resolution", help="WIDTHxHEIGHT, instead of --width/--height")
    p.add_argument("--view", type=float, nargs=3, default=(10.0, 10.0, 3.0), metavar=("X", "Y", "Z"),
                   help="direction from which the camera looks at the C.G. (default 10 10 3)")
    p.add_argument("--gl", choices=("auto", "egl", "osmesa"), default="auto", help="offscreen OpenGL backend")
    p.add_argument("--geometry", help="GEOENG wireframe for the video (default: the example's, else a box)")
    p.set_defaults(func=_cmd_transient)

    p = sub.add_parser("picture", help="PNG still: elastic and torque axes (--axes) or a mode's extreme poses (--mode N)")
    _add_input(p)
    p.add_argument("--axes", action="store_true", help="draw the elastic axes and the torque roll axis")
    p.add_argument("--mode", type=int, help="draw mode N's two extreme poses over the rest pose")
    _add_render_options(p, video=False)
    p.set_defaults(func=_cmd_picture)

    p = sub.add_parser("interactive", help="ENGSIM's guided run in the terminal: the input tables, changing values, "
                                           "the level of output and the two-letter menu (thesis Appendix A)")
    _add_input(p)
    p.add_argument("--transcript", metavar="FILE", help="write the whole dialogue (prompts, answers, output) to FILE")
    p.add_argument("--geometry", help="GEOENG wireframe of the pictures (default: a GEOENG beside the input, else a box)")
    p.set_defaults(func=_cmd_interactive)
    return top


def main(argv=None) -> int:
    """Run the CLI; returns the exit code."""
    caught = []
    args = None
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        # warnings for developers (an old matplotlib's use of a newer pyparsing, ...) are not the user's business,
        # as in Python's own default filters: the user sees what engsim and the numerics have to say
        for category in (DeprecationWarning, PendingDeprecationWarning, ImportWarning, ResourceWarning):
            warnings.simplefilter("ignore", category)
        try:
            parser = _build_parser()
            args = parser.parse_args(argv)
            args.argv = list(sys.argv[1:] if argv is None else argv)  # the exact command line (report headers)
            if args.version:
                from engsim.util.version import ENGSIM_VERSION as __version__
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
        except MemoryError:  # a request the limits let through but this machine cannot hold: no traceback
            print(f"error: {getattr(args, 'command', 'engsim')} could not be completed: it ran out of memory; ask "
                  "for less (a smaller study, frequency count, population or run), or use a larger machine",
                  file=sys.stderr)
            return 1
        except KeyboardInterrupt:  # Ctrl-C: outputs are written atomically, so nothing is left half-written
            print(f"error: {getattr(args, 'command', 'engsim')} interrupted", file=sys.stderr)
            return 130
        finally:
            for w in caught:
                print(f"warning: {w.message}", file=sys.stderr)
    return code


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
