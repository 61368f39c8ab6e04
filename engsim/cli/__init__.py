"""Command line interface: ``engsim <command> ...``. The only package that prints.

Exit codes: 0 success; 1 a check failed or could not be completed (``verify``: a
failed check, or a run that diverged, a blind identification short of modes,
overdamped modes; the message says which and why); 2 bad input or usage only
(including a request beyond a cost limit, which names the option and the limit).

:func:`main` assembles the top parser from the command modules (each has ``register(subparsers)``,
its arguments next to its handler, and ``run(args) -> int``) and is the one place that turns an
engsim error into its exit code and one line on stderr, the library's parameter names
(``timestep=1e-4``) translated back into the running command's flags (``--timestep 1e-4``).

The commands, one module each:

- :mod:`engsim.cli.solve` -- natural frequencies, modes, axes, static deflection, mount forces
- :mod:`engsim.cli.static` -- the static equilibrium of each load case on the mount curves
- :mod:`engsim.cli.convert` -- legacy input <-> TOML, and mount tables to TOML
- :mod:`engsim.cli.mjcf` -- the MuJoCo model of a system
- :mod:`engsim.cli.verify` -- the MuJoCo cross-validation
- :mod:`engsim.cli.frf` -- the damped frequency response, mount forces, idle shake, plots
- :mod:`engsim.cli.excitation` -- the crank train's free forces, moments and torque by engine order
- :mod:`engsim.cli.orders` -- mount forces by engine order over rpm, the Campbell diagram
- :mod:`engsim.cli.dynamic_stiffness` -- a frequency-dependent mount's curve (``dynamic-stiffness``)
- :mod:`engsim.cli.fit_mount` -- a lumped mount model fitted to a table, a decoupler to tables at amplitudes (``fit-mount``)
- :mod:`engsim.cli.batch` -- many inputs and studies, and the batch report
- :mod:`engsim.cli.sensitivity` -- analytic derivatives by each parameter
- :mod:`engsim.cli.optimize` -- the best mount layout of a design file
- :mod:`engsim.cli.calibrate` -- a model fitted to measured modes
- :mod:`engsim.cli.report` -- the HTML design report
- :mod:`engsim.cli.animate` -- mode videos
- :mod:`engsim.cli.transient` -- a time-domain event in MuJoCo
- :mod:`engsim.cli.picture` -- PNG stills of the axes or a mode
- :mod:`engsim.cli.interactive` -- ENGSIM's dialogue
- :mod:`engsim.cli.serve` -- the local web app (``serve``)

and what they share:

- :mod:`engsim.cli.common` -- the parser class, the shared argument groups, input and output helpers
- :mod:`engsim.cli.rendering` -- the options of the rendering commands
- :mod:`engsim.cli.progress` -- the progress display on stderr
- :mod:`engsim.cli.flags` -- the library's ``name=value`` back into the command's flags
- :mod:`engsim.cli.malloc` -- malloc tuning of the command's process (batch)

Importing this package or building the parser (``engsim --help``) loads neither MuJoCo nor
matplotlib: each handler imports what its command needs when it runs, and a command line that names a
command imports that command's module and builds its options alone.
"""

from __future__ import annotations

import sys
import warnings

from engsim.cli.common import Parser, UsageError
from engsim.cli.flags import translate
from engsim.cli.progress import Progress
from engsim.errors import EngsimError, InputError, SimulationError

__all__ = ["main", "build_parser", "COMMANDS"]


class _Command:
    """A command module of :data:`COMMANDS` (``register``, ``run``, ...), imported when first used: a command line
    that names a command imports (and, in a checkout without bytecode, compiles) that command's module alone."""

    def __init__(self, name: str):
        self.__name__ = f"engsim.cli.{name}"

    def __getattr__(self, attr):
        import importlib
        return getattr(importlib.import_module(self.__name__), attr)

    def __repr__(self):
        return f"<command module {self.__name__!r}>"


#: The command modules in the order ``engsim --help`` lists them.
COMMANDS = tuple(_Command(name) for name in (
    "solve", "static", "convert", "mjcf", "verify", "frf", "excitation", "orders", "dynamic_stiffness", "fit_mount",
    "batch", "sensitivity", "optimize", "calibrate", "report", "animate", "transient", "picture", "interactive",
    "serve"))

#: The display of tests/test_verify.py and tests/test_batch.py, which patch ``engsim.cli._Progress``;
#: the class is :class:`engsim.cli.progress.Progress` (the same object).
_Progress = Progress


def build_parser(only: str | None = None) -> Parser:
    """The ``engsim`` parser: ``--version`` and one subparser per module of :data:`COMMANDS`.

    ``only``: the name of a command (``"solve"``) to register alone, as :func:`main` does for a command line
    that starts with one (the other commands' options, and what their defaults import, are not built); any
    other value: every command.
    """
    top = Parser(prog="engsim", description="Rigid-body engine-on-mounts dynamics (ENGSIM), cross-validated by MuJoCo.")
    top.add_argument("--version", action="store_true", help="print the version and exit")
    sub = top.add_subparsers(dest="command", parser_class=Parser)
    chosen = [m for m in COMMANDS if m.__name__.rpartition(".")[2].replace("_", "-") == only] or COMMANDS
    for command in chosen:
        command.register(sub)
    top.commands = sub.choices
    return top


def __getattr__(name):
    """``engsim.cli.<command>``: the command's module, imported on first use (as an eager import would have)."""
    if any(c.__name__ == f"engsim.cli.{name}" for c in COMMANDS):
        import importlib
        return importlib.import_module(f"engsim.cli.{name}")
    raise AttributeError(f"module 'engsim.cli' has no attribute {name!r}")


def _first_command(argv):
    """The command a command line starts with (None when it starts with an option, ``--help`` or ``--version``)."""
    words = sys.argv[1:] if argv is None else list(argv)
    return words[0] if words and not str(words[0]).startswith("-") else None


def _flags(parser, args) -> dict:
    """The running command's options, ``dest`` -> flag (empty before a command was parsed)."""
    command = getattr(args, "command", None)
    if parser is None or command not in parser.commands:
        return {}
    return parser.commands[command].flags


def _error(exc, args) -> tuple:
    """``(exit code, message)`` of an error a command raised: bad input or usage 2, a check that could
    not be completed 1, out of memory 1, Ctrl-C 130."""
    command = getattr(args, "command", None) or "engsim"
    if isinstance(exc, (UsageError, InputError)):
        return 2, str(exc)
    if isinstance(exc, SimulationError):  # a check (a simulation) that could not be completed: not bad input
        text = " ".join(str(exc).split())
        if "could not be completed" not in text:
            text = f"{command} could not be completed: {text}"
        return 1, text
    if isinstance(exc, EngsimError):
        return 2, " ".join(str(exc).split())
    if isinstance(exc, OSError):
        return 2, f"{exc.filename or ''}: {exc.strerror or exc}"
    if isinstance(exc, MemoryError):  # a request the limits let through but this machine cannot hold
        return 1, (f"{command} could not be completed: it ran out of memory; ask for less (a smaller study, "
                   "frequency count, population or run), or use a larger machine")
    return 130, f"{command} interrupted"  # Ctrl-C: outputs are written atomically, nothing is left half-written


def _flag_names(exc, text: str, flags: dict) -> str:
    """``text`` of ``exc`` with the library's ``name=value`` as the command's flags; a file name (an
    OSError's, an InputError's location) is left as it is."""
    if isinstance(exc, OSError):
        return text
    if isinstance(exc, InputError):
        where = (exc.path or "<input>") + ("" if exc.line is None else f":{exc.line}")
        if text.startswith(where):
            return where + translate(text[len(where):], flags)
    return translate(text, flags)


def _dispatch(parser, argv, args_out: list) -> int:
    """Parse ``argv`` and run its command (``args_out`` receives the parsed arguments for the handler)."""
    args = parser.parse_args(argv)
    args_out.append(args)
    args.argv = list(sys.argv[1:] if argv is None else argv)  # the exact command line (report headers)
    if args.version:
        from engsim.util.version import ENGSIM_VERSION
        print(f"engsim {ENGSIM_VERSION}")
        return 0
    if not getattr(args, "func", None):
        parser.print_help(sys.stderr)
        return 2
    return args.func(args)


def main(argv=None) -> int:
    """Run the CLI; returns the exit code.

    An engsim error, a file that cannot be read or written, running out of memory and Ctrl-C are one
    line on stderr (``error: ...``, no traceback) and an exit code; warnings follow as ``warning: ...``
    lines.  Messages name the running command's flags where the library names its parameters.
    """
    parser, parsed = None, []
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        # warnings for developers (an old matplotlib's use of a newer pyparsing, ...) are not the user's business,
        # as in Python's own default filters: the user sees what engsim and the numerics have to say
        for category in (DeprecationWarning, PendingDeprecationWarning, ImportWarning, ResourceWarning):
            warnings.simplefilter("ignore", category)
        try:
            parser = build_parser(only=_first_command(argv))
            code = _dispatch(parser, argv, parsed)
        except (UsageError, EngsimError, OSError, MemoryError, KeyboardInterrupt) as exc:
            args = parsed[0] if parsed else None
            code, text = _error(exc, args)
            print(f"error: {_flag_names(exc, text, _flags(parser, args))}", file=sys.stderr)
        finally:
            flags = _flags(parser, parsed[0] if parsed else None)
            for w in caught:
                print(f"warning: {translate(str(w.message), flags)}", file=sys.stderr)
    return code
