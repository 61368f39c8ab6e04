"""ENGSIM's guided interactive run (thesis chapter 6 and Appendix A): ``engsim interactive``.

The dialogue of the sample run, with today's outputs:

1. the banner, then ``ENTER NAME OF FILE ...`` (skipped when a file is given);
2. the input tables, then ``DO YOU WANT TO CHANGE ANY OF THESE VALUES``: an
   edit loop over a mount's position, rates, angles and damping, the weight or
   mass, the C.G. and the inertia (two-letter codes, or a name of the pinned
   parameter vocabulary such as ``mount1.rates.compression``); every new value
   goes through the file readers' own rules and messages
   (:mod:`engsim.io.validate`, the model's :class:`~engsim.errors.ModelError`),
   and the input file is never touched;
3. ``ENTER COMPREHENSIVE LEVEL OF OUTPUT`` (:data:`LEVELS`), the ratio and
   normalization prompts and the results in Appendix A's order;
4. the menu of two-letter options (:data:`MENU`).

The dialogue is a small state machine (:class:`Dialogue`, one method per
state, each returning the next state's name) over an input/output pair
(:class:`Console`), so it runs the same on a terminal (readline line editing
and history, colour), on piped answers (``engsim interactive < answers.txt``:
each answer is echoed after its prompt, so the output reads like the thesis's
printout) and in-process on ``io.StringIO`` streams.  The library never
prints: everything goes to the console's output stream.

Every prompt re-asks, with the reason, on an answer it cannot use; the end of
input (Ctrl-D) leaves with exit code 0, Ctrl-C with 130; files are written
atomically, so an interrupted write leaves no half-written file.
"""

from __future__ import annotations

import dataclasses
import os
import re
import sys
import time
import warnings
from pathlib import Path

import numpy as np

from engsim.errors import EngsimError, InputError, ModelError

__all__ = ["Console", "Dialogue", "run", "LEVELS", "MENU", "EDIT_CODES", "EXIT_OK", "EXIT_INTERRUPTED"]

EXIT_OK = 0
#: 128 + SIGINT, as a shell reports a program ended by Ctrl-C.
EXIT_INTERRUPTED = 130

#: What each comprehensive level of output adds (each level prints everything of the levels below it).
LEVELS = {
    1: "Appendix A: mass and stiffness matrices, center of elasticity and elastic axes, torque roll axis "
       "direction; static deflection of the C.G. and the mounts; mode shapes and natural frequencies",
    2: "+ the viscous and structural damping matrices, and the kinetic-energy distribution of every mode",
    3: "+ the elastic torque roll axis (and its angle to the torque roll axis), and the static load of every "
       "mount: its deflection in its own P Q R axes and its force in X Y Z and P Q R",
    4: "+ the complex (damped) modes: natural and damped frequencies, damping ratios, complex mode shapes",
}

#: The menu's two-letter options and what each does (ENGSIM's, then the ones it did not have).
MENU = {
    "MS": "mode shape: a PNG still of a mode seen from an eye point (ENGSIM's VIEWPOINT, e.g. 10 10 3), "
          "and on request its MP4 animation",
    "EA": "elastic axes: the table (center of elasticity, elastic axes, torque roll axis) and a PNG picture",
    "MF": "mount forces: each mode's force through each mount, normalized to the mode's largest resultant",
    "FR": "frequency response: asks the excitation, the range and the damping; writes the FRF and "
          "mount-force plots and prints the table of peaks",
    "NO": "change the mode-shape normalization (mass, stiffness, largest DOF) and print the modes again",
    "IN": "new input file: writes the current data (with your changes) as an input file, engsim TOML "
          "for a *.toml name, ENGSIM's legacy layout otherwise",
    "RS": "restart with the same data (with your changes): the tables, the change prompt, the level",
    "NU": "restart with new data: asks for another input file",
    "QU": "quit",
    "KE": "kinetic-energy table: each DOF's share of each mode's kinetic energy",
    "VE": "verify with MuJoCo: the cross-validation table of engsim verify (a few seconds)",
    "HE": "help: this list",
}

_MENU_LINES = (
    " MODE SHAPES--(MS) ELASTIC AXIS---(EA) RESTART PROGRAM---(RS)",
    " MOUNT FORCES-(MF) FREQ RESPONSE--(FR) RESTART W/NU DATA-(NU)",
    " CHG NORM-----(NO) NEW INPUT FILE-(IN) QUIT--------------(QU)",
    " KIN. ENERGY--(KE) MUJOCO VERIFY--(VE) HELP--------------(HE)",
)

#: The edit loop's two-letter codes: (what it changes, quantity).
EDIT_CODES = {
    "PO": ("mount", "position"), "RA": ("mount", "rates"), "AN": ("mount", "angles_deg"),
    "VD": ("mount", "viscous"), "SD": ("mount", "structural"),
    "WE": ("body", "weight"), "MA": ("body", "mass"), "CG": ("body", "cg"), "IN": ("body", "inertia"),
}

_EDIT_LINES = (
    " MOUNT POSITION---(PO)  MOUNT RATES------(RA)  MOUNT ANGLES-----(AN)",
    " VISCOUS DAMPING--(VD)  STRUCT. DAMPING--(SD)  WEIGHT-----------(WE)",
    " MASS-------------(MA)  C.G.-------------(CG)  INERTIA----------(IN)",
    " or a parameter name such as mount1.rates.compression, engine.cg.z, engine.inertia.xy",
)

_RATE = ("compression", "lateral", "fore_aft")
_XYZ = ("x", "y", "z")
# quantity -> (entry names, shown entry names, unit, kind of engsim.io.validate.KINDS, input table to show)
_QUANTITIES = {
    "position": (_XYZ, ("X", "Y", "Z"), "M, GLOBAL", "length", "coordinates"),
    "rates": (_RATE, ("COMPRESSION", "LATERAL", "FORE/AFT"), "N/M", "rate", "stiffness"),
    "angles_deg": (_XYZ, ("THETAX", "THETAY", "THETAZ"), "DEGREES", "angle", "stiffness"),
    "viscous": (_RATE, ("COMPRESSION", "LATERAL", "FORE/AFT"), "N-SEC/M", "viscous", "damping"),
    "structural": (_RATE, ("COMPRESSION", "LATERAL", "FORE/AFT"), "N/M", "structural", "damping"),
    "weight": (("weight",), ("WEIGHT",), "N", "weight", "weight"),
    "mass": (("mass",), ("MASS",), "KG", "mass", "weight"),
    "cg": (_XYZ, ("X", "Y", "Z"), "M, GLOBAL", "length", "coordinates"),
    "inertia": (("xx", "yy", "zz", "xy", "xz", "yz"), ("XX", "YY", "ZZ", "XY", "XZ", "YZ"),
                "KG*M^2, THE TENSOR AS IN THE MASS MATRIX", "inertia", "inertia"),
}
# parameters.Slot.field -> quantity
_SLOT_FIELDS = {"positions": "position", "rates": "rates", "angles": "angles_deg", "viscous": "viscous",
                "structural": "structural", "mass": "mass", "cg": "cg", "inertia": "inertia"}
_INERTIA_INDEX = {"xx": (0, 0), "yy": (1, 1), "zz": (2, 2), "xy": (0, 1), "xz": (0, 2), "yz": (1, 2)}

_NORMALIZATIONS = {"MA": "mass", "ST": "stiffness", "LD": "largest"}

#: A number as the legacy reader takes it (Fortran's D exponent too).
_NUMBER = re.compile(r"^[+-]?(?:\d+\.?\d*|\.\d+)(?:[eEdD][+-]?\d+)?$")
_SPLIT = re.compile(r"[\s,]+")
#: Longest free-text answer (a title) kept; longer answers are refused.
MAX_TEXT = 200
#: Long actions (verification, videos) report progress once this many seconds have passed.
PROGRESS_DELAY_S = 2.0

_BANNER = r"""
 M     M  SSSSS  U   U
 MM   MM  S      U   U
 M M M M  SSSSS  U   U
 M  M  M      S  U   U
 M     M  SSSSS  UUUUU

 ENGSIM
 RIGID BODY ENGINE DYNAMICS SIMULATION
 ** engsim {version}: the guided run of ENGSIM Rev. 7.1 (JUL 26, 1982) **
 (answers in capitals or not; RETURN takes the value in brackets; Ctrl-D or QU leaves)
"""


class _EndOfInput(Exception):
    """Standard input ended (Ctrl-D on a terminal, the end of a piped file)."""


class _Again(Exception):
    """An answer that cannot be used: the reason, shown before the prompt is asked again."""


def _isatty(stream) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError, OSError):
        return False


_readline_ready = False


def _enable_readline() -> None:
    """Line editing and history for ``input()`` (GNU readline or libedit, where Python has it)."""
    global _readline_ready
    if _readline_ready:
        return
    _readline_ready = True
    try:
        import readline  # noqa: F401  (importing it is what turns line editing on for input())
    except ImportError:  # pragma: no cover - Python built without readline
        pass


class Console:
    """The dialogue's input and output: the streams, and how a prompt is asked on them.

    Parameters
    ----------
    stdin, stdout : text streams (default ``sys.stdin``, ``sys.stdout``)
    terminal : bool, optional
        Ask with ``input()`` (readline line editing and history).  Default:
        when both streams are the process's own and both are terminals.
    color : bool, optional
        ANSI colour for prompts and messages.  Default: only when ``stdout``
        is a terminal, ``NO_COLOR`` is unset and ``TERM`` is not ``dumb``.
    echo : bool, optional
        Write each answer after its prompt (a piped run then reads like a
        printed dialogue).  Default: unless standard input is a terminal that
        echoes it itself.

    Everything written and every answer is also kept in :attr:`record` (no
    colour codes), the text of ``--transcript``.
    """

    def __init__(self, stdin=None, stdout=None, *, terminal=None, color=None, echo=None):
        self.stdin = sys.stdin if stdin is None else stdin
        self.stdout = sys.stdout if stdout is None else stdout
        in_tty, out_tty = _isatty(self.stdin), _isatty(self.stdout)
        if terminal is None:
            terminal = in_tty and out_tty and self.stdin is sys.stdin and self.stdout is sys.stdout
        if color is None:
            color = out_tty and not os.environ.get("NO_COLOR") and os.environ.get("TERM", "") != "dumb"
        self.terminal = bool(terminal)
        self.color = bool(color)
        self.echo = (not (in_tty and out_tty)) if echo is None else bool(echo)
        self.record: list = []

    # -- output
    def _paint(self, text: str, code: str, *, prompt: bool = False) -> str:
        if not self.color or not text:
            return text
        on, off = f"\x1b[{code}m", "\x1b[0m"
        if prompt:  # readline counts the prompt's width: mark the escapes as invisible
            on, off = f"\001{on}\002", f"\001{off}\002"
        return f"{on}{text}{off}"

    def write(self, text: str) -> None:
        self.record.append(text)
        self.stdout.write(text)
        self.stdout.flush()

    def blank(self) -> None:
        """An empty line, unless the output already ends with one."""
        if not "".join(self.record[-2:]).endswith("\n\n"):
            self.write("\n")

    def lines(self, text: str) -> None:
        """Write ``text`` and end it with a line break."""
        self.write(text if text.endswith("\n") else text + "\n")

    def say(self, text: str) -> None:
        """A message of the program (a file written, a result), highlighted on a terminal."""
        self.record.append(text + "\n")
        self.stdout.write(self._paint(text, "1;32") + "\n")
        self.stdout.flush()

    def warn(self, text: str) -> None:
        """Why an answer was refused, or why an action could not be done."""
        self.record.append(text + "\n")
        self.stdout.write(self._paint(text, "1;33") + "\n")
        self.stdout.flush()

    # -- input
    def read(self, prompt: str) -> str:
        """Show ``prompt`` (its last line is the question; the answer follows it) and return the answer line.

        Raises ``_EndOfInput`` at the end of input; ``KeyboardInterrupt`` goes through.
        """
        head, _, question = prompt.rpartition("\n")
        if head:
            self.write(head + "\n")
        question += " "
        if self.terminal:
            _enable_readline()
            self.stdout.flush()
            try:
                answer = input(self._paint(question, "1;36", prompt=True))
            except EOFError:
                self.record.append(question + "\n")
                self.stdout.write("\n")
                raise _EndOfInput from None
            self.record.append(question + answer + "\n")
            return answer
        self.record.append(question)
        self.stdout.write(self._paint(question, "1;36"))
        self.stdout.flush()
        line = self.stdin.readline()
        if not line:
            self.record.append("\n")
            self.stdout.write("\n")
            raise _EndOfInput
        answer = line.rstrip("\r\n")
        self.record.append(answer + "\n")
        self.stdout.write((answer if self.echo else "") + "\n")
        return answer

    def ask(self, prompt: str, parse, *, default: str | None = None):
        """Ask until ``parse(answer)`` returns a value; an empty answer is ``default`` when there is one.

        ``parse`` raises ``_Again(reason)`` (or an engsim error) for an answer it cannot use.
        """
        while True:
            answer = self.read(prompt).strip()
            if not answer:
                if default is None:
                    self.warn(" ?? AN ANSWER IS NEEDED HERE")
                    continue
                answer = default
            try:
                return parse(answer)
            except _Again as exc:
                self.warn(f" ?? {exc}")
            except (EngsimError, OSError) as exc:
                self.warn(f" ?? {_message(exc)}")


def _message(exc) -> str:
    """One line for an error, without a file name where the value came from an answer."""
    if isinstance(exc, InputError) and exc.path in ("", "answer"):
        parts = [p for p in (exc.field, exc.message) if p]
        text = ": ".join(parts) + (f"; {exc.hint}" if exc.hint else "")
    elif isinstance(exc, OSError):
        text = f"{exc.filename + ': ' if exc.filename else ''}{exc.strerror or exc}"
    else:
        text = str(exc)
    return " ".join(text.split())


# ---- answer parsers ---------------------------------------------------------------------------------------------

def _yes_no(answer: str) -> bool:
    a = answer.strip().upper()
    if a in ("Y", "YES"):
        return True
    if a in ("N", "NO"):
        return False
    raise _Again(f"{answer!r} is not an answer to a yes-or-no question: enter Y or N")


def _code(choices: dict, what: str):
    def parse(answer: str):
        a = answer.strip().upper()
        if a in choices:
            return a
        raise _Again(f"{answer[:40]!r} is not {what}: enter one of {', '.join(choices)}")
    return parse


def _integer(lo: int, hi: int, what: str):
    def parse(answer: str) -> int:
        a = answer.strip()
        if not re.fullmatch(r"[+-]?\d{1,9}", a):
            raise _Again(f"{a[:40]!r} is not a whole number: enter {what} from {lo} to {hi}")
        v = int(a)
        if not lo <= v <= hi:
            raise _Again(f"{v} is outside {lo}..{hi}: enter {what} from {lo} to {hi}")
        return v
    return parse


def _number(token: str, what: str) -> float:
    if not _NUMBER.match(token):
        raise _Again(f"{token[:40]!r} is not a number: {what}")
    v = float(token.replace("d", "e").replace("D", "e"))
    if not np.isfinite(v):
        raise _Again(f"{token[:40]!r} is beyond the range of double precision (about 1.8e308): {what}")
    return v


def _numbers(n: int, what: str, keep=None):
    """``n`` numbers separated by spaces or commas; with ``keep`` (the current values) ``*`` keeps one."""
    def parse(answer: str) -> list:
        tokens = [t for t in _SPLIT.split(answer.strip()) if t]
        if len(tokens) != n:
            raise _Again(f"expected {n} number{'s' if n > 1 else ''}, got {len(tokens)}: {what}")
        out = []
        for i, t in enumerate(tokens):
            out.append(keep[i] if keep is not None and t == "*" else _number(t, what))
        return out
    return parse


def _text(answer: str) -> str:
    if len(answer) > MAX_TEXT:
        raise _Again(f"a title of {len(answer)} characters is longer than {MAX_TEXT}: give a shorter one")
    if any(ord(c) < 32 for c in answer):
        raise _Again("the title holds control characters: type plain text")
    return answer


def _file_name(suffixes=None, what: str = "file"):
    def parse(answer: str) -> Path:
        p = Path(os.path.expanduser(answer.strip()))
        if p.is_dir():
            raise _Again(f"{str(p)!r} is a folder: give a {what} name")
        if suffixes and p.suffix.lower() not in suffixes:
            raise _Again(f"{str(p)!r}: a {what} needs one of the extensions {', '.join(suffixes)}")
        return p
    return parse


class _Progress:
    """Progress of a long action on the dialogue's output: one line per stage, after the first 2 s."""

    def __init__(self, console: Console, what: str):
        self.console, self.what = console, what
        self.t0 = time.perf_counter()
        self.stage = None

    def __call__(self, done, total, stage=""):
        now = time.perf_counter()
        stage = re.sub(r"\s*\d+%$", "", str(stage))
        if now - self.t0 < PROGRESS_DELAY_S or stage == self.stage:
            return
        self.stage = stage
        self.console.lines(f"   ... {self.what}: {done}/{total} {stage} ({now - self.t0:.0f} s)")


# ---- the dialogue -----------------------------------------------------------------------------------------------

class Dialogue:
    """ENGSIM's dialogue on a :class:`Console`: ``run()`` returns the exit code.

    Parameters
    ----------
    console : Console
    path : path-like, optional
        The input file (legacy or TOML); without it the dialogue asks for one.
    geometry : path-like, optional
        GEOENG wireframe of the pictures (default: a ``GEOENG`` beside the
        input file, else a box; the first picture asks, with that default).
    """

    def __init__(self, console: Console, *, path=None, geometry=None):
        self.c = console
        self.path = Path(path) if path is not None else None
        self.geometry_path = Path(geometry) if geometry is not None else None
        self.geometry = None
        self.geometry_asked = geometry is not None
        self.system = None
        self.level = 1
        self.ratio = None
        self.normalization = "largest"
        self._sol = None
        self._sol_key = None
        self.written: list = []
        self.view = (10.0, 10.0, 3.0)

    # -- the state machine
    def run(self) -> int:
        from engsim.util.version import ENGSIM_VERSION as __version__
        try:
            self.c.write(_BANNER.format(version=__version__).lstrip("\n") + "\n")
            state = "load" if self.path is not None else "file"
            while state is not None:
                state = getattr(self, f"_state_{state}")()
        except _EndOfInput:
            self.c.lines(" END OF INPUT: LEAVING ENGSIM")
            return EXIT_OK
        except KeyboardInterrupt:
            self.c.lines("\n INTERRUPTED (CTRL-C): LEAVING ENGSIM")
            return EXIT_INTERRUPTED
        except BrokenPipeError:  # the reader of the output went away (``| head``): nothing more to say
            if self.c.stdout is sys.stdout:  # and no second error when Python flushes stdout at exit
                devnull = os.open(os.devnull, os.O_WRONLY)
                os.dup2(devnull, sys.stdout.fileno())
                os.close(devnull)
            return EXIT_OK
        self.c.lines(" ENGSIM ENDS" + (f"; FILES WRITTEN: {', '.join(str(p) for p in self.written)}"
                                       if self.written else ""))
        return EXIT_OK

    def _state_file(self):
        def parse(answer):
            p = Path(os.path.expanduser(answer))
            self._load(p)
            return p
        self.path = self.c.ask(" ENTER NAME OF FILE WITH MOUNT GEOMETRY, STIFFNESSES, and DAMPING", parse)
        self.geometry_asked, self.geometry, self.geometry_path = False, None, None
        return "tables"

    def _state_load(self):
        self._load(self.path)  # the CLI has read it once already: an error here ends the run (exit 2)
        return "tables"

    def _load(self, path):
        from engsim.analysis.linear import check_system
        from engsim.io import read_input
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            system = read_input(path, check=check_system)
        for w in caught:
            self.c.warn(f" WARNING: {' '.join(str(w.message).split())}")
        self.system = system
        self.ratio = None
        self._sol = None

    def _state_tables(self):
        from engsim.report.text import format_input_tables
        self.c.write("\n")
        self.c.write(format_input_tables(self.system))
        return "change"

    def _state_change(self):
        if not self.c.ask(" DO YOU WANT TO CHANGE ANY OF THESE VALUES ENTER Y OR N", _yes_no):
            return "level"
        self._edit()
        return "change"

    def _state_level(self):
        self.level = self.c.ask(" ENTER COMPREHENSIVE LEVEL OF OUTPUT (MINIMUM= 1 MAXIMUM= 4)",
                                _integer(1, 4, "the level of output"))
        return "results"

    def _state_results(self):
        from engsim.analysis.solution import DEFAULT_STATIC_RATIO
        from engsim.io.limits import RATIO_MAX, RATIO_MIN
        sections = ["mass", "stiffness"] + (["viscous", "structural"] if self.level >= 2 else []) + \
            ["elastic", "torque"] + (["etra"] if self.level >= 3 else [])
        sol = self._solution(self.ratio or DEFAULT_STATIC_RATIO)
        if sol is None:
            return "tables"
        self._print(sol, sections)

        def ratio(answer):
            v = _number(answer, f"enter the dynamic/static stiffness ratio, {RATIO_MIN:g} to {RATIO_MAX:g} "
                                "(1 to 3 for real mounts)")
            if not RATIO_MIN <= v <= RATIO_MAX:
                raise _Again(f"the dynamic/static stiffness ratio must be between {RATIO_MIN:g} and {RATIO_MAX:g} "
                             f"(1 to 3 for real mounts), got {answer}")
            return v
        self.ratio = self.c.ask(f" ENTER VALUE FOR (DYNAMIC/STATIC) STIFFNESS [{self.ratio or DEFAULT_STATIC_RATIO:g}]",
                                ratio, default=f"{self.ratio or DEFAULT_STATIC_RATIO!r}")
        sol = self._solution(self.ratio)
        if sol is None:
            return "tables"
        self._print(sol, ["static"])
        if self.level >= 3:
            from engsim.report.text import format_static_loads
            self.c.write(format_static_loads(sol) + "\n")
        return "normalization"

    def _state_normalization(self):
        code = self.c.ask(" Choose the MODE SHAPE NORMALIZATION method\n"
                          " MASS----(MA) STIFFNESS---(ST) LARGEST DOF--(LD)",
                          _code(_NORMALIZATIONS, "a normalization"))
        self.normalization = _NORMALIZATIONS[code]
        sol = self._solution(self.ratio)
        if sol is None:
            return "tables"
        self._print(sol, ["shapes", "frequencies"] + (["kinetic_energy"] if self.level >= 2 else []))
        if self.level >= 4:
            self._complex_modes()
        return "menu"

    def _state_menu(self):
        self.c.blank()
        code = self.c.ask(" Choose one of the options by entering the two letters.\n" + "\n".join(_MENU_LINES)
                          + "\n OPTION", _code(MENU, "an option"))
        action = getattr(self, f"_option_{code.lower()}")
        try:
            return action()
        except (EngsimError, OSError) as exc:  # an action that could not be done: say why, back to the menu
            self.c.warn(f" ?? {code} COULD NOT BE COMPLETED: {_message(exc)}")
            return "menu"

    # -- results
    def _solution(self, ratio):
        from engsim.analysis.solution import solve
        key = (id(self.system), ratio)
        if self._sol is None or self._sol_key != key:
            try:
                self._sol = solve(self.system, ratio=ratio)
            except EngsimError as exc:
                self.c.warn(f" ?? THE MODEL CANNOT BE SOLVED: {_message(exc)}")
                return None
            self._sol_key = key
        return self._sol

    def _print(self, sol, sections):
        from engsim.report.text import format_section
        self.c.blank()
        for name in sections:
            self.c.write(format_section(sol, name, normalization=self.normalization) + "\n")

    def _complex_modes(self):
        from engsim.analysis.frf import damped_modes
        from engsim.report.text import format_complex_modes
        if self.system.has_dynamic:  # issue 12: complex modes need frequency-independent mounts
            from engsim.analysis import dynamic_stiffness as ds
            eff = ds.effective_frequencies(self.system)
            labels = ", ".join(f"{a.label} ({a.model.kind})" for a in ds.dynamic_axes(self.system))
            self.c.lines("\n".join([
                f" NO COMPLEX MODES: THE MOUNT AXES {labels.upper()} HAVE A FREQUENCY-DEPENDENT STIFFNESS",
                " (THE FORCED RESPONSE, FR, USES K*(F) AT EVERY FREQUENCY). EFFECTIVE NATURAL FREQUENCIES",
                " (EACH SUCH AXIS AT K'(F) AT THE MODE'S OWN FREQUENCY):",
                "   MODE   REFERENCE HZ   EFFECTIVE HZ",
                *[f"   {j + 1:4d}   {r:12.3f}   {e:12.3f}"
                  for j, (r, e) in enumerate(zip(eff.reference_hz, eff.effective_hz))]]))
            return
        try:
            cm = damped_modes(self.system, "both")
        except EngsimError as exc:
            self.c.warn(f" ?? NO COMPLEX MODES: {_message(exc)}")
            return
        self.c.write(format_complex_modes(cm) + "\n")

    # -- the edit loop
    def _edit(self):
        s = self.system
        code = self.c.ask(" WHAT DO YOU WANT TO CHANGE?  ENTER THE TWO LETTERS\n" + "\n".join(_EDIT_LINES)
                          + "\n CHANGE", self._edit_choice)
        owner_kind, quantity, owner, entries = code
        if owner is None:
            owner = self._ask_owner(owner_kind)
        names, shown, unit, kind, table = _QUANTITIES[quantity]
        if entries is None:
            entries = list(range(len(names)))
        current = self._current(owner_kind, owner, quantity)
        label = self._label(owner_kind, owner)
        shown_now = " ".join(f"{shown[i]} {current[i]:.6g}" for i in entries)
        keep = [current[i] for i in entries]
        what = (f"{len(entries)} number{'s' if len(entries) > 1 else ''} in {unit} "
                f"({' '.join(shown[i] for i in entries)}; * keeps one, RETURN keeps all)")
        self.c.lines(f" {label} {quantity.upper().replace('_DEG', '')} NOW ({unit}): {shown_now}")

        def parse(answer):
            values = _numbers(len(entries), f"enter {what}", keep)(answer)
            new = list(current)
            for i, v in zip(entries, values):
                new[i] = v
            return self._changed(owner_kind, owner, quantity, new, label)
        system = self.c.ask(f" ENTER THE NEW VALUES: {what}", parse, default=" ".join(repr(v) for v in keep))
        if system is s:
            self.c.say(" NOTHING CHANGED")
            return
        self.system = system
        self._sol = None
        after = self._current(owner_kind, owner, quantity)
        self.c.say(f" CHANGED {label} {quantity.upper().replace('_DEG', '')} ({unit}): "
                   + " ".join(f"{shown[i]} {after[i]:.6g}" for i in entries)
                   + "  (the input file is not changed; IN writes a new one)")
        self._show_table(table, owner_kind, owner)

    def _edit_choice(self, answer):
        a = answer.strip()
        if a.upper() in EDIT_CODES:
            kind, quantity = EDIT_CODES[a.upper()]
            if kind == "body" and self.system.n_bodies == 1:
                return kind, quantity, 0, None
            return kind, quantity, None, None
        if "." in a:
            return self._parameter(a)
        raise _Again(f"{a[:40]!r} is not something that can be changed: enter one of {', '.join(EDIT_CODES)} "
                     "or a parameter name such as mount1.rates.compression")

    def _parameter(self, name):
        """A name of the pinned vocabulary (engsim.parameters) -> (kind, quantity, owner index, entries)."""
        from engsim import parameters
        s = self.system

        class _Layout:  # what parameters.resolve reads
            body_names = s.body_names
            mount_names = tuple(m.name for m in s.mounts)
        slots = parameters.resolve(name, _Layout)  # a ModelError names the vocabulary
        if slots[0].field not in _SLOT_FIELDS:  # the rotational rates: not among ENGSIM's quantities
            raise ModelError(f"{name}: the dialogue changes ENGSIM's quantities only", field="name",
                             hint="change rotational rates in the TOML file")
        quantity = _SLOT_FIELDS[slots[0].field]
        kind = "mount" if slots[0].field in ("positions", "rates", "angles", "viscous", "structural") else "body"
        names = _QUANTITIES[quantity][0]
        if quantity == "mass":
            return kind, quantity, slots[0].owner, [0]
        return kind, quantity, slots[0].owner, [names.index(sl.name.rsplit(".", 1)[1]) for sl in slots]

    def _ask_owner(self, kind):
        s = self.system
        if kind == "mount":
            names = [m.name for m in s.mounts]
            prompt = f" ENTER THE MOUNT NUMBER (1-{len(names)}) OR NAME"
        else:
            names = list(s.body_names)
            prompt = f" WHICH BODY? ENTER ITS NUMBER (1-{len(names)}) OR NAME ({', '.join(names)})"

        def parse(answer):
            a = answer.strip()
            if a in names:
                return names.index(a)
            if re.fullmatch(r"\d{1,9}", a) and 1 <= int(a) <= len(names):
                return int(a) - 1
            shown = ", ".join(names[:6]) + (", ..." if len(names) > 6 else "")
            raise _Again(f"{a[:40]!r} is not a {kind} here: enter 1 to {len(names)} or a name ({shown})")
        return self.c.ask(prompt, parse)

    def _label(self, kind, owner):
        s = self.system
        if kind == "mount":
            return f"MOUNT {owner + 1} ({s.mounts[owner].name})"
        return s.all_bodies[owner].name.upper()

    def _current(self, kind, owner, quantity) -> list:
        s = self.system
        if kind == "mount":
            return list(getattr(s.mounts[owner], quantity))
        b = s.all_bodies[owner]
        if quantity == "mass":
            return [b.mass]
        if quantity == "weight":
            return [b.mass * s.gravity]
        if quantity == "cg":
            return list(b.cg)
        t = b.inertia_array
        return [float(t[i, j]) for i, j in _INERTIA_INDEX.values()]

    def _changed(self, kind, owner, quantity, values, label):
        """The system with the new values, through the readers' checks; raises with their message."""
        from engsim.analysis.linear import check_system as singular_stiffness_check
        from engsim.io.validate import Where, check_body, check_system, check_values
        s = self.system
        if values == self._current(kind, owner, quantity):
            return s
        names, shown, unit, vkind, _ = _QUANTITIES[quantity]
        where = Where("answer")
        check_values(list(values), vkind,
                     lambda k: (where.at(f"{label} {shown[k].lower()}"), repr(values[k])))
        try:
            if kind == "mount":
                mounts = list(s.mounts)
                mounts[owner] = dataclasses.replace(mounts[owner], **{quantity: tuple(values)})
                new = dataclasses.replace(s, mounts=tuple(mounts))
            else:
                b = s.all_bodies[owner]
                if quantity in ("mass", "weight"):
                    mass = values[0] / s.gravity if quantity == "weight" else values[0]
                    check_values([mass], "mass", lambda k: (where.at(f"{label} mass"), f"{mass:g}"))
                    body = dataclasses.replace(b, mass=mass)
                elif quantity == "cg":
                    body = dataclasses.replace(b, cg=tuple(values))
                else:
                    t = np.zeros((3, 3))
                    for v, (i, j) in zip(values, _INERTIA_INDEX.values()):
                        t[i, j] = t[j, i] = v
                    # the input's principal-axis angles described the old inertia: dropped
                    body = dataclasses.replace(b, inertia=t, principal_angles_deg=None)
                check_body(body, where.at(f"{label} inertia"))
                new = (dataclasses.replace(s, body=body) if owner == 0 else
                       dataclasses.replace(s, bodies=tuple(body if i + 1 == owner else x
                                                           for i, x in enumerate(s.bodies))))
        except ModelError as exc:
            raise _Again(_message(exc)) from None
        check_system(new, where.at("mounts"), singular_stiffness_check)
        return new

    def _show_table(self, table, kind, owner):
        from engsim.report.text import format_inertia, format_input_tables
        s = self.system
        if table == "inertia":
            self.c.write(format_inertia(s.all_bodies[owner]))
            return
        sections = ("bodies",) if s.n_bodies > 1 and kind == "body" else (table,)
        self.c.write(format_input_tables(s, sections))

    # -- the menu's options
    def _option_he(self):
        self.c.lines(" THE OPTIONS")
        for code, what in MENU.items():
            self.c.lines(f"   {code}  {what}")
        self.c.lines(" THE LEVELS OF OUTPUT")
        for level, what in LEVELS.items():
            self.c.lines(f"   {level}   {what}")
        return "menu"

    def _option_qu(self):
        return None

    def _option_rs(self):
        return "tables"

    def _option_nu(self):
        return "file"

    def _option_no(self):
        return "normalization"

    def _option_mf(self):
        self._print(self._solution(self.ratio), ["mount_forces"])
        return "menu"

    def _option_ke(self):
        self._print(self._solution(self.ratio), ["kinetic_energy"])
        return "menu"

    def _option_in(self):
        from engsim.io import input_format, input_units, write_input
        from engsim.io.toml_input import write_toml
        path = self._output(" ENTER THE NAME OF THE NEW INPUT FILE (*.toml: engsim TOML; any other name: "
                            "ENGSIM's legacy layout)", None, None, "input file")
        if path is None:
            return "menu"
        if input_format(path) == "toml":
            units = input_units(self.path) if self.path is not None and input_format(self.path) == "toml" else "SI"
            write_toml(self.system, path, units=units)
        else:
            from engsim.errors import ModelError
            from engsim.io.legacy import TOML_HINT
            try:
                write_input(self.system, path, "legacy")
            except ModelError as exc:  # the library's hint names the Python call: here it is a *.toml name
                if exc.hint != TOML_HINT:
                    raise
                raise ModelError(exc.message, field=exc.field,
                                 hint="write it as TOML instead (a *.toml name)") from None
        self._wrote(path)
        return "menu"

    def _option_ea(self):
        sol = self._solution(self.ratio)
        self._print(sol, ["elastic", "torque", "etra"])
        view = self._viewpoint()
        path = self._output(" ENTER THE PLOT FILE NAME", "axes.png", (".png",), "picture (PNG)")
        if path is None:
            return "menu"
        picture = self._picture_prompts(view, "ELASTIC and TORQUE AXIS")
        if picture is None:
            return "menu"
        render, geometry, options = picture
        self._wrote(render.picture_axes(self.system, path, geometry=geometry, options=options))
        return "menu"

    def _picture_prompts(self, view, default_title):
        """The title, mounts and geometry prompts of a picture: ``(render module, geometry, RenderOptions)``,
        or None when rendering is not available."""
        title = self.c.ask(f" ENTER THE PLOT TITLE [{default_title}]", _text, default=default_title)
        mounts = self.c.ask(" DO YOU WANT TO DRAW IN THE MOUNTS YES OR NO ? [Y]", _yes_no, default="Y")
        geometry = self._geometry()
        render = self._render()
        if render is None:
            return None
        return render, geometry, render.RenderOptions(view=view, title=title, draw_mounts=mounts)

    def _option_ms(self):
        sol = self._solution(self.ratio)
        n = self.system.n_dof
        while True:
            mode = self.c.ask(f" ENTER THE MODE NUMBER TO BE SHOWN (1-{n})", _integer(1, n, "a mode number"))
            view = self._viewpoint()
            path = self._output(" ENTER THE PLOT FILE NAME", f"mode{mode}.png", (".png",), "picture (PNG)")
            if path is not None:
                picture = self._picture_prompts(view, f"MODE {mode} {sol.frequencies_hz[mode - 1]:.2f} HZ")
                if picture is None:
                    return "menu"
                render, geometry, options = picture
                self._wrote(render.picture_mode(self.system, mode, path, geometry=geometry, options=options))
                if self.c.ask(" ALSO WRITE THE ANIMATION (MP4) YES OR NO ? [N]", _yes_no, default="N"):
                    video = self._output(" ENTER THE VIDEO FILE NAME", f"mode{mode}.mp4", (".mp4",), "video (MP4)")
                    if video is not None:
                        progress = _Progress(self.c, "animation")
                        self._wrote(render.animate_mode(self.system, mode, video, geometry=geometry, options=options,
                                                        progress=progress))
            if not self.c.ask(" DO ANOTHER MODE YES OR NO ? [N]", _yes_no, default="N"):
                return "menu"

    def _option_fr(self):
        from engsim.analysis import frf
        from engsim.report import frf as frf_report
        from engsim.report import plots
        s = self.system
        excitation = self.c.ask(" ENTER THE EXCITATION: torque:AXIS[@BODY] or force:AXIS[@POINT] "
                                "(e.g. torque:crank, torque:y, force:z@mount1) [torque:crank]",
                                lambda a: frf.parse_excitation(a, s), default="torque:crank")

        def grid(answer):
            lo, hi = _numbers(2, "enter the lowest and highest frequency in Hz, e.g. 1 50")(answer)
            return frf.frequency_grid(lo, hi, system=s)
        freqs = self.c.ask(" ENTER THE FREQUENCY RANGE FMIN FMAX (HZ; 500 POINTS) [1 50]", grid, default="1 50")
        damping = self.c.ask(" ENTER THE DAMPING: BOTH, VISCOUS, STRUCTURAL OR NONE [BOTH]",
                             _code({d.upper(): d for d in frf.DAMPING_MODELS}, "a damping model"), default="BOTH")
        damping = damping.lower()
        path = self._output(" ENTER THE PLOT FILE NAME (.png or .svg)", "frf.png", (".png", ".svg"), "plot")
        resp = frf.frequency_response(s, excitation, freqs, damping=damping)
        cm = None if s.has_dynamic else frf.damped_modes(s, damping)  # k*(f) mounts: no complex modes (issue 12)
        sol = self._solution(self.ratio)
        if path is not None:
            self._wrote(plots.plot_frf(resp, sol.frequencies_hz, path))
            forces = path.with_name(f"{path.stem}-mount-forces{path.suffix}")
            self._wrote(plots.plot_mount_forces(resp, None, sol.frequencies_hz, forces))
        self.c.write(frf_report.format_text(resp, cm, gravity=self.system.gravity) + "\n")
        return "menu"

    def _option_ve(self):
        self._select_gl(quiet=True)  # before mujoco is imported, so pictures still work afterwards
        from engsim.report.verify import format_table
        from engsim.sim.verify import verify
        self.c.lines(" VERIFYING WITH MUJOCO (the checks of engsim verify) ...")
        result = verify(self.system, ratio=self.ratio, progress=_Progress(self.c, "verify"))
        self.c.write(format_table(result) + "\n")
        return "menu"

    # -- helpers of the options
    def _viewpoint(self):
        def parse(answer):
            v = _numbers(3, "enter the eye point X Y Z, e.g. 10 10 3")(answer)
            if not any(v):
                raise _Again("the eye point 0 0 0 is the C.G. itself: give a direction such as 10 10 3")
            return tuple(v)
        self.view = self.c.ask(" ENTER VIEWPOINT (EYE POINT X Y Z) [" + " ".join(f"{v:g}" for v in self.view) + "]",
                               parse, default=" ".join(repr(v) for v in self.view))
        return self.view

    def _output(self, prompt, default, suffixes, what):
        """A file name to write (asks before overwriting; never the input file); None when not confirmed."""
        parse = _file_name(suffixes, what)
        path = self.c.ask(prompt + (f" [{default}]" if default else ""), parse, default=default)
        if self.path is not None and path.exists() and path.resolve() == self.path.resolve():
            self.c.warn(f" ?? {path} is the input file in use: changes never touch it; give another name")
            return self._output(prompt, default, suffixes, what)
        if path.exists() and not self.c.ask(f" {path} EXISTS. OVERWRITE IT YES OR NO ?", _yes_no):
            return None
        return path

    def _geometry(self):
        from engsim.io import read_geoeng
        if not self.geometry_asked:
            self.geometry_asked = True
            beside = self.path.parent / "GEOENG" if self.path is not None else None
            default = str(beside) if beside is not None and beside.is_file() else "BOX"
            answer = self.c.ask(f" ENTER THE GEOMETRY DISPLAY FILE (GEOENG wireframe; BOX: a box) [{default}]",
                                lambda a: None if a.upper() == "BOX" else (read_geoeng(a), Path(a))[1],
                                default=default)
            self.geometry_path = answer
        if self.geometry is None and self.geometry_path is not None:
            self.geometry = read_geoeng(self.geometry_path)
        return self.geometry

    def _select_gl(self, quiet=False):
        from engsim.render.gl import GLError, select_gl
        try:
            select_gl("auto")
            return True
        except GLError as exc:
            if not quiet:
                self.c.warn(f" ?? NO PICTURES: {_message(exc)}")
            return False

    def _render(self):
        """engsim.render.video, with an offscreen GL backend chosen first (None when there is none)."""
        if not self._select_gl():
            return None
        from engsim.render import video
        return video

    def _wrote(self, path):
        self.written.append(Path(path))
        self.c.say(f" WROTE {path}")


def run(path=None, *, stdin=None, stdout=None, transcript=None, geometry=None, terminal=None, color=None) -> int:
    """Run the dialogue; returns the exit code (0 after QU or the end of input, 130 after Ctrl-C).

    ``transcript``: a file that receives the whole dialogue (prompts, answers
    and output, without colour), written atomically when the dialogue ends,
    however it ends.
    """
    console = Console(stdin, stdout, terminal=terminal, color=color)
    try:
        return Dialogue(console, path=path, geometry=geometry).run()
    finally:
        if transcript is not None:
            from engsim.io.atomic import write_text_atomic
            write_text_atomic(transcript, "".join(console.record))
