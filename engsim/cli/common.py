"""What the commands share: the parser class, the argument groups most commands take (the input
selection, ``--units``, ``--json``, ``-o``, ``--case``, the MuJoCo options, ``--gl``) and the helpers
that turn those arguments into inputs (the input file, its geometry, the operating point) and name
what a command wrote.

Nothing heavy is imported here at import time: building the parser for ``engsim --help`` loads no
numerics, no MuJoCo and no matplotlib; every helper that needs them imports them when called.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

__all__ = ["UsageError", "Parser", "add_input", "add_units", "add_json", "add_output", "add_case", "add_idle_shake", "add_gl",
           "add_sim_options", "input_path", "load", "geometry", "at_case", "emit", "wrote", "option",
           "command_line", "verify_written", "INTEGRATORS", "GL_BACKENDS"]

#: MuJoCo integrators a command accepts (``--integrator``).
INTEGRATORS = ("RK4", "Euler", "implicit", "implicitfast")
#: Offscreen OpenGL backends (``--gl``).
GL_BACKENDS = ("auto", "egl", "osmesa")


class UsageError(Exception):
    """Bad usage of the command line (exit 2): the message names the flags."""


class Parser(argparse.ArgumentParser):
    """The parser of ``engsim`` and of each command.

    Options are never abbreviated (``frf --plot f.png`` is an unknown option, not ``--plots``, a folder
    named f.png), an error is one line and exit code 2 (:class:`UsageError`), and :attr:`flags` maps
    each option's ``dest`` to its first long option string (``"fit_tables"`` -> ``"--fit-tables"``):
    the table the error handler translates the library's ``name=value`` back to flags with.  The top
    parser's :attr:`commands` maps each command's name to its parser.
    """

    def __init__(self, *args, **kwargs):
        self.commands: dict = {}  # the top parser's: command name -> its parser (engsim.cli.build_parser)
        self.flags: dict = {}  # before argparse's own __init__ adds -h/--help through add_argument
        kwargs.setdefault("allow_abbrev", False)
        super().__init__(*args, **kwargs)

    def add_argument(self, *args, **kwargs):
        action = super().add_argument(*args, **kwargs)
        long = [s for s in action.option_strings if s.startswith("--")]
        if long and action.dest != "help":
            self.flags.setdefault(action.dest, long[0])
        return action

    def error(self, message):  # one line, exit code 2
        raise UsageError(f"{self.prog}: {message}")


# --------------------------------------------------------------------------- argument groups
def add_input(p):
    """The input: a file (``input``) or a bundled example (``--example NAME``)."""
    p.add_argument("input", nargs="?", help="input file: ENGSIM legacy (INPUT.2 layout) or engsim TOML (*.toml)")
    p.add_argument("--example", metavar="NAME", help="use a bundled example instead of a file (v6-diesel)")


def add_units(p, *, default, help):
    """``--units SI|mm``: the unit system of what the command writes."""
    p.add_argument("--units", choices=("SI", "mm"), default=default, help=help)


def add_json(p, help="print one JSON object"):
    """``--json``: one JSON object on stdout instead of the text report."""
    p.add_argument("--json", action="store_true", help=help)


def add_output(p, help, *, required=False):
    """``-o/--output``: the file (or folder) the command writes."""
    p.add_argument("-o", "--output", required=required, help=help)


def add_case(p, help="work at the operating point of this load case ([[load_cases]]; engsim static): the "
                     "tangent model there"):
    """``--case NAME``: a load case of the input ([[load_cases]])."""
    p.add_argument("--case", metavar="NAME", default=None, help=help)


def add_idle_shake(p, idle_help: str):
    """``--idle-rpm`` (its help: ``idle_help``) with the cylinder-count approximation's ``--cylinders``,
    ``--torque-amplitude`` and ``--harmonics`` (used without a [crank_train])."""
    p.add_argument("--idle-rpm", type=float, help=idle_help)
    p.add_argument("--cylinders", type=int, default=None, help="cylinders of the four-stroke engine (default 6; "
                                                            "without a [crank_train])")
    p.add_argument("--torque-amplitude", default=None, help="N*m, one value or one per harmonic (default 100; "
                                                             "without a [crank_train])")
    p.add_argument("--harmonics", type=int, default=3, help="harmonics of the firing frequency (default 3)")


def add_gl(p, help="offscreen OpenGL backend"):
    """``--gl``: the offscreen OpenGL backend, chosen before MuJoCo is imported."""
    p.add_argument("--gl", choices=GL_BACKENDS, default="auto", help=help)


def add_sim_options(p, *, verifying=False):
    """``--mounts``, ``--timestep``, ``--integrator`` of a MuJoCo model.  ``verifying``: the verifier's own
    defaults (None: 1 ms, or finer for a model whose highest mode needs it; with ``--mjcf`` the file's)."""
    from engsim.sim.defaults import DEFAULT_INTEGRATOR, DEFAULT_TIMESTEP, MOUNT_BACKENDS
    p.add_argument("--mounts", choices=MOUNT_BACKENDS, default="tendon",
                   help="mount model: spring-damper tendons (exact to first order) or soft connect constraints")
    if verifying:
        p.add_argument("--timestep", type=float, default=None,
                       help=f"s (default {DEFAULT_TIMESTEP}, or finer so that the highest mode has 10 steps a cycle; "
                            "with --mjcf the file's)")
        p.add_argument("--integrator", default=None, choices=INTEGRATORS,
                       help=f"MuJoCo integrator (default {DEFAULT_INTEGRATOR}; with --mjcf the file's)")
    else:
        p.add_argument("--timestep", type=float, default=DEFAULT_TIMESTEP, help=f"s (default {DEFAULT_TIMESTEP})")
        p.add_argument("--integrator", default=DEFAULT_INTEGRATOR, choices=INTEGRATORS,
                       help=f"MuJoCo integrator (default {DEFAULT_INTEGRATOR})")


# --------------------------------------------------------------------------- arguments -> inputs
def input_path(args) -> Path:
    """The input file: ``args.input``, or the bundled example ``args.example`` (exactly one of them)."""
    from engsim.examples import EXAMPLES, example_path
    if args.example and args.input:
        raise UsageError("give either an input file or --example, not both")
    if args.example:
        if args.example not in EXAMPLES:
            raise UsageError(f"unknown example {args.example!r}; available: {', '.join(EXAMPLES)}")
        return example_path(args.example)
    if not args.input:
        raise UsageError("no input: give an input file or --example v6-diesel")
    return Path(args.input)


def load(args):
    """The :class:`~engsim.model.system.EngineSystem` of the input (:func:`input_path`)."""
    from engsim.workflows.inputs import read_input
    return read_input(input_path(args))


def geometry(args):
    """The GEOENG wireframe of ``--geometry``, else the example's, else None (a box is drawn)."""
    from engsim.examples import EXAMPLES, example_path
    from engsim.io import read_geoeng
    if getattr(args, "geometry", None):
        return read_geoeng(args.geometry)
    if args.example and args.example in EXAMPLES:
        return read_geoeng(example_path(args.example, "geometry"))
    return None


def at_case(args, system):
    """``--case NAME`` of frf, optimize: the linear model at that load case's operating point (issue 11): the
    tangent system with the preload's stiffness (its K is the whole dynamic tangent, as solve --case's)."""
    if not getattr(args, "case", None):
        return system
    from engsim.analysis.operating_point import case_system
    return case_system(system, args.case, ratio=getattr(args, "ratio", None))


def option(name, parse):
    """``parse()``, its OptionError naming the command-line option ``name``.

    A message that already starts with the option, as the flag or as the library's parameter
    (``idle_rpm=-5.0: ...``, which the error handler turns into ``--idle-rpm -5.0: ...``), is kept.
    """
    from engsim.errors import OptionError
    try:
        return parse()
    except OptionError as exc:
        text = str(exc)
        named = text.startswith((name, name.lstrip("-").replace("-", "_") + "="))
        raise OptionError(text if named else f"{name}: {text}") from None


def command_line(args) -> str:
    """The exact command line, for a report's header (``engsim`` and the arguments, shell-quoted)."""
    import shlex
    return "engsim " + shlex.join(getattr(args, "argv", None) or [])


def verify_written(system) -> tuple:
    """``engsim verify`` of a model a command wrote (optimize, calibrate --verify), with progress:
    ``(passed, failures)``."""
    from engsim.cli.progress import Progress
    from engsim.sim.verify import verify
    progress = Progress("verify")
    try:
        check = verify(system, progress=progress)
    finally:
        progress.close()
    return bool(check.passed), tuple(check.to_dict().get("failures", ()))


# --------------------------------------------------------------------------- output
def emit(text: str, output):
    """``text`` to the file ``output`` (atomically), or to stdout without one."""
    if output:
        from engsim.io.atomic import write_text_atomic
        write_text_atomic(output, text)
    else:
        sys.stdout.write(text)


def wrote(paths):
    """Name the files a command wrote (stderr, so stdout stays for data)."""
    paths = [Path(p) for p in paths]
    if len(paths) == 1:
        sys.stderr.write(f"wrote {paths[0]}\n")
        return
    folders = {p.parent for p in paths}
    where = f" in {folders.pop()}/" if len(folders) == 1 else ""
    sys.stderr.write(f"wrote {len(paths)} files{where}: {', '.join(p.name if where else str(p) for p in paths)}\n")
