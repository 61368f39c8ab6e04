"""The input-validation layer that every reader goes through, each rule written once.

- :func:`read_input_text`: a file is read only when it is a regular file no
  larger than :data:`~engsim.io.limits.MAX_INPUT_BYTES` (``os.stat`` first,
  then a read capped one byte past the limit), decoded (a UTF-8 byte-order
  mark is dropped; TOML must be UTF-8, a bad byte is named by line and
  column), and must end with a line break (a file cut short usually does not).
- :func:`split_lines`: lines are split on ``\\n`` only, so form feed, vertical
  tab, U+0085 and U+2028/9 never shift a line number.
- numbers are real numbers: :func:`toml_float` refuses booleans, strings and
  anything that is not a number; :func:`check_values` refuses NaN, infinity
  and values that overflow double precision (``1e309``, ``1D999``, a
  400-digit integer), negative rates and dampings, and values outside the
  ranges of :mod:`engsim.io.limits`, with the range in the message.
- :func:`check_body` (principal moments of inertia in range and resolvable;
  the model itself checks positive definiteness and A + B >= C),
  :func:`check_system` (no free rigid-body mode), :func:`check_count`
  (mounts, bodies: the limits of what a request may cost).

Every error is an :class:`~engsim.errors.InputError`: one line with file,
line (where there is one), field, what is wrong and how to fix it.
"""

from __future__ import annotations

import codecs
import decimal
import math
import os
import re
import stat
import warnings
from decimal import Decimal

import numpy as np

from engsim.errors import InputError, InputWarning, ModelError
from engsim.io import limits

__all__ = ["Where", "read_input_text", "split_lines", "clip", "toml_float", "toml_array", "show_toml",
           "check_values", "check_body", "check_system", "check_principal_axes", "check_count", "parse_count",
           "KINDS"]

#: The given principal axes are checked against the inertia matrix; half a
#: degree is above the rounding of angles printed to 0.01 deg and of a matrix
#: printed to 0.01 kg m^2, and below any real mistake in the data.
PRINCIPAL_AXES_TOLERANCE_DEG = 0.5

#: Longest piece of the input quoted in a message (a line of random bytes
#: must not make a message of a megabyte).
_CLIP = 40

#: Decimal context of the exact unit shifts: far more digits than any TOML float carries.
DECIMAL_CONTEXT = decimal.Context(prec=200, Emax=decimal.MAX_EMAX, Emin=decimal.MIN_EMIN)

_NONFINITE_TEXT = re.compile(r"^[+-]?(nan|inf|infinity)$", re.IGNORECASE)
_LIMITS_MODULE = "engsim.io.limits"


class Where:
    """File, line and field of a value, for its error message.

    ``line`` may be a callable, evaluated only when an error is raised (the
    TOML reader finds lines lazily: a file that reads cleanly costs nothing).
    """

    __slots__ = ("path", "_line", "field")

    def __init__(self, path, line=None, field=""):
        self.path = str(path)
        self._line = line
        self.field = field

    @property
    def line(self):
        return self._line() if callable(self._line) else self._line

    def at(self, field=None, line=...):
        """The same place with another field (and/or line)."""
        return Where(self.path, self._line if line is ... else line, self.field if field is None else field)

    def error(self, message, hint="") -> InputError:
        return InputError(message, path=self.path, line=self.line, field=self.field, hint=hint)


def clip(text, n: int = _CLIP) -> str:
    """``repr`` of a piece of input, shortened to about ``n`` characters."""
    text = str(text)
    return repr(text if len(text) <= n else text[:n] + "...")


# ---- files -----------------------------------------------------------------------------------------------

_FILE_KINDS = ((stat.S_ISDIR, "a folder"), (stat.S_ISFIFO, "a FIFO (named pipe)"), (stat.S_ISCHR, "a character device"),
               (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket"))


def _not_regular(mode) -> str:
    return next((name for test, name in _FILE_KINDS if test(mode)), "not a regular file")


def read_input_text(path, *, utf8: bool, what: str = "input file") -> str:
    """The text of an input file, after the checks of the module docstring.

    ``utf8``: a byte that is not UTF-8 is an error (TOML); otherwise it reads
    as U+FFFD, which is an error only where a number was expected (legacy).
    """
    where = Where(path)
    name = str(path)
    try:
        st = os.stat(name)
    except OSError as exc:
        raise where.error(f"cannot read file ({exc.strerror or exc})", "check the file name") from None
    if not stat.S_ISREG(st.st_mode):
        raise where.error(f"is {_not_regular(st.st_mode)}, not a regular file", f"give the path of an {what}")
    _check_size(st.st_size, where, what)
    try:
        fd = os.open(name, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_NOCTTY", 0))
    except OSError as exc:
        raise where.error(f"cannot read file ({exc.strerror or exc})", "check the file's permissions") from None
    try:
        st = os.fstat(fd)  # the file opened is the file checked
        if not stat.S_ISREG(st.st_mode):
            raise where.error(f"is {_not_regular(st.st_mode)}, not a regular file", f"give the path of an {what}")
        with os.fdopen(fd, "rb", closefd=True) as fh:
            fd = None
            data = fh.read(limits.MAX_INPUT_BYTES + 1)
    except OSError as exc:
        raise where.error(f"cannot read file ({exc.strerror or exc})", "check the file") from None
    finally:
        if fd is not None:
            os.close(fd)
    _check_size(len(data), where, what)  # it may have grown since the stat
    return decode_input(data, path=name, utf8=utf8, what=what)


def _check_size(size, where, what):
    if size > limits.MAX_INPUT_BYTES:
        raise where.error(f"the {what} is {size} bytes, more than the limit of {limits.MAX_INPUT_BYTES} bytes "
                          f"({_LIMITS_MODULE}.MAX_INPUT_BYTES)",
                          "check that this is an input file (100,000 mounts take about 34 MB)")


def decode_input(data: bytes, *, path, utf8: bool, what: str = "input file") -> str:
    """Bytes of an input file to text: BOM dropped, UTF-8 checked, a final line break required."""
    where = Where(path)
    if data.startswith(codecs.BOM_UTF8):
        data = data[len(codecs.BOM_UTF8):]
    if not data.strip():
        raise where.at("file").error(f"the {what} is empty",
                                     f"give an {what} (README: 'TOML input', 'The legacy format')")
    if utf8:
        try:
            text = data.decode("utf-8")
        except UnicodeDecodeError as exc:
            line = data.count(b"\n", 0, exc.start) + 1
            col = exc.start - (data.rfind(b"\n", 0, exc.start) + 1) + 1
            raise InputError(f"byte 0x{data[exc.start]:02x} at column {col} is not UTF-8", path=str(path), line=line,
                             field="encoding",
                             hint="save the file as UTF-8 (e.g. iconv -f latin1 -t utf-8 FILE)") from None
    else:
        text = data.decode("utf-8", errors="replace")
    if not text.endswith("\n"):
        lines = split_lines(text)
        raise InputError(f"the file does not end with a line break, so it may be cut short (its last line is "
                         f"{clip(lines[-1].strip())})", path=str(path), line=len(lines), field="end of file",
                         hint="if the file is complete, add a line break after its last line")
    return text


def split_lines(text: str) -> list:
    """Lines split on ``\\n`` only (``\\r\\n`` ends a line as well; other separators are characters of a line)."""
    return text.split("\n")


# ---- numbers -----------------------------------------------------------------------------------------------

def _describe(value) -> str:
    if isinstance(value, list):
        return "an array"
    if isinstance(value, dict):
        return "a table"
    return f"a {type(value).__name__}"


def show_toml(value) -> str:
    """A TOML value as the file wrote it, shortened."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, Decimal)):
        text = str(value)
        return text if len(text) <= _CLIP else text[:12] + f"...({len(text)} characters)"
    if isinstance(value, list):
        inner = ", ".join(show_toml(v) for v in value[:4]) + (", ..." if len(value) > 4 else "")
        return f"[{inner}]"
    if isinstance(value, str):
        return clip(value)
    return _describe(value)


class _NotANumber(Exception):
    """A TOML value that is not a number: (message, hint), located by the caller."""


def toml_leaf(value, exp) -> float:
    """A TOML number (int, or the Decimal of a float) times ``10**exp``; NaN/inf/overflow come back as NaN/inf."""
    t = type(value)
    if t is Decimal:
        if exp:
            return float(value.scaleb(exp, DECIMAL_CONTEXT)) if value.is_finite() else float(value)
        return float(value)  # float() of a huge Decimal is inf, of NaN nan
    if t is int:
        if exp:
            return float(Decimal(value).scaleb(exp, DECIMAL_CONTEXT))
        try:
            return float(value)
        except OverflowError:
            return math.inf if value > 0 else -math.inf
    if isinstance(value, bool):
        raise _NotANumber(f"{show_toml(value)} is a boolean, not a number", "write a number such as 1.0")
    if isinstance(value, str):
        raise _NotANumber(f"{clip(value)} is a string, not a number", "write the number without quotes")
    if isinstance(value, (int, Decimal)):  # subclasses
        return toml_leaf(Decimal(value), exp)
    raise _NotANumber(f"expected a number, got {_describe(value)} {show_toml(value)}", "write one number here")


def toml_float(value, exp, where: Where) -> float:
    """A TOML number (int or the Decimal of a float) times ``10**exp`` as a float; anything else is an error.

    NaN, infinity and overflow come back as NaN/inf for :func:`check_values`
    to report (it knows the field's range).
    """
    try:
        return toml_leaf(value, exp)
    except _NotANumber as exc:
        raise where.error(*exc.args) from None


def _shape_of(value):
    if not isinstance(value, list):
        return ()
    shapes = {_shape_of(v) for v in value}
    if len(shapes) > 1:
        return None
    inner = shapes.pop() if shapes else ()
    return None if inner is None else (len(value),) + inner


def toml_array(value, shape: tuple, exp, where: Where):
    """A TOML value of ``shape`` (``()``, ``(3,)``, ``(3, 3)``, ...) as a float array, and its flat raw elements.

    ``exp``: the power of ten of the unit, one for all, or a tuple (one per
    element of a 1-D array).  Element fields are ``FIELD[i]`` / ``FIELD[i][j]``.
    ``show_toml(raw[k])`` is element k as the file wrote it.
    """
    if shape == ():
        return np.array(toml_float(value, exp, where)), [value]
    want = " x ".join(map(str, shape))
    if not isinstance(value, list):
        raise where.error(f"expected shape {shape} ({want} numbers), got {_describe(value)} {show_toml(value)}",
                          f"give {want} numbers in brackets")
    if len(shape) == 1 and len(value) == shape[0] and not isinstance(exp, tuple) and not exp \
            and all(type(v) is Decimal for v in value):
        return np.array([float(v) for v in value]), value  # the common case (float() of a huge Decimal is inf)
    if len(shape) == 1 and len(value) == shape[0] and not any(isinstance(v, list) for v in value):
        flat = value
    else:
        got = _shape_of(value)
        if got is None:
            raise where.error(f"expected shape {shape}, got rows of different lengths", f"give {want} numbers")
        if got != shape:
            raise where.error(f"expected shape {shape}, got {got}", f"give {want} numbers")
        flat = [v for row in value for v in row] if len(shape) == 2 else list(np.array(value, dtype=object).ravel())
    exps = exp if isinstance(exp, tuple) else None
    out = []
    for k, v in enumerate(flat):
        try:
            out.append(toml_leaf(v, exps[k] if exps else exp))
        except _NotANumber as exc:
            idx = np.unravel_index(k, shape)
            raise where.at(where.field + "".join(f"[{i}]" for i in idx)).error(*exc.args) from None
    return np.array(out, dtype=float).reshape(shape), flat


class _Kind:
    __slots__ = ("what", "unit", "sign", "lo", "hi", "limit")

    def __init__(self, what, unit, sign, lo, hi, limit):
        self.what, self.unit, self.sign, self.lo, self.hi, self.limit = what, unit, sign, lo, hi, limit


_M = "MAGNITUDE_MIN/MAX"
#: What each kind of value may be (SI): ``sign`` is "any" (|x| <= hi),
#: "nonneg" (0, or lo <= x <= hi) or "positive" (lo <= x <= hi).
KINDS = {
    "length": _Kind("coordinate", "m", "any", 0.0, limits.LENGTH_MAX, "LENGTH_MAX"),
    "angle": _Kind("angle", "deg", "any", 0.0, limits.ANGLE_MAX_DEG, "ANGLE_MAX_DEG"),
    "rate": _Kind("rate", "N/m", "nonneg", limits.MAGNITUDE_MIN, limits.MAGNITUDE_MAX, _M),
    "viscous": _Kind("viscous damping", "N*s/m", "nonneg", limits.MAGNITUDE_MIN, limits.MAGNITUDE_MAX, _M),
    "structural": _Kind("structural damping", "N/m", "nonneg", limits.MAGNITUDE_MIN, limits.MAGNITUDE_MAX, _M),
    "mass": _Kind("mass", "kg", "positive", limits.MAGNITUDE_MIN, limits.MAGNITUDE_MAX, _M),
    "weight": _Kind("weight", "N", "positive", limits.MAGNITUDE_MIN, limits.MAGNITUDE_MAX, _M),
    "gravity": _Kind("gravity", "m/s^2", "positive", limits.MAGNITUDE_MIN, limits.MAGNITUDE_MAX, _M),
    "inertia": _Kind("inertia entry", "kg*m^2", "any", 0.0, limits.MAGNITUDE_MAX, "MAGNITUDE_MAX"),
    "value": _Kind("value", "", "any", 0.0, limits.MAGNITUDE_MAX, "MAGNITUDE_MAX"),
    "force": _Kind("force", "N", "any", 0.0, limits.MAGNITUDE_MAX, "MAGNITUDE_MAX"),
    "torque": _Kind("torque", "N*m", "any", 0.0, limits.MAGNITUDE_MAX, "MAGNITUDE_MAX"),
    "acceleration": _Kind("acceleration", "g", "any", 0.0, limits.MAGNITUDE_MAX, "MAGNITUDE_MAX"),
    "ratio": _Kind("dynamic/static stiffness ratio", "", "positive", limits.RATIO_MIN, limits.RATIO_MAX,
                   "RATIO_MIN/MAX"),
    "component": _Kind("direction component", "", "any", 0.0, 2.0, "a unit vector's"),
}


def _range_text(k: _Kind) -> str:
    u = f" {k.unit}" if k.unit else ""
    if k.sign == "any":
        return f"-{k.hi:g} to {k.hi:g}{u}"
    return f"{k.lo:g} to {k.hi:g}{u}" + (" (or 0)" if k.sign == "nonneg" else "")


def _same_number(shown: str, x: float) -> bool:
    try:
        return float(shown.replace("d", "e").replace("D", "e")) == x
    except ValueError:
        return False


#: Arrays up to this size are checked element by element in Python (faster than numpy for a mount's 3 values).
_SMALL = 16


def out_of_range(values: np.ndarray, kind: str) -> np.ndarray:
    """Mask of the float array ``values`` that ``kind`` does not allow (NaN and infinity included): the
    rule of :func:`check_values`, for whole arrays (a reader's bulk path checks all mounts at once)."""
    k = KINDS[kind]
    v = np.asarray(values, dtype=float)
    with np.errstate(invalid="ignore"):
        a = np.abs(v)
        if k.sign == "any":
            return ~(a <= k.hi)
        if k.sign == "nonneg":
            return ~((v == 0) | ((v >= k.lo) & (v <= k.hi)))  # a negative value too (as element by element)
        return ~((v >= k.lo) & (v <= k.hi))


def check_values(values, kind: str, item) -> None:
    """Raise the InputError of the first value (flat order) that ``kind`` does not allow.

    ``item(k)`` gives ``(Where, text as written)`` of flat element ``k``; it
    is called only for the element that is wrong.
    """
    k = KINDS[kind]
    small = type(values) is list and len(values) <= _SMALL
    v = values if small else np.asarray(values, dtype=float).ravel()
    if small or v.size <= _SMALL:
        vals, lo, hi = (values if small else v.tolist()), k.lo, k.hi
        if k.sign == "any":
            i = next((i for i, x in enumerate(vals) if not -hi <= x <= hi), None)
        elif k.sign == "nonneg":
            i = next((i for i, x in enumerate(vals) if not (x == 0 or lo <= x <= hi)), None)
        else:
            i = next((i for i, x in enumerate(vals) if not lo <= x <= hi), None)
        if i is None:
            return
    else:
        bad = out_of_range(v, kind)
        if not bad.any():
            return
        i = int(np.argmax(bad))
    x = float(vals[i] if small else v[i])
    where, shown = item(i)
    limit = f"{_LIMITS_MODULE}.{k.limit}"
    if not math.isfinite(x):
        if _NONFINITE_TEXT.match(shown) or math.isnan(x):
            raise where.error(f"{clip(shown)} is not a finite number", "give a finite value")
        raise where.error(f"{clip(shown)} is beyond the range of double precision (about 1.8e308)",
                          f"a {k.what} must be within {_range_text(k)} ({limit})")
    if k.sign == "nonneg" and x < 0:
        raise where.error(f"negative {k.what} {shown}", f"{k.what} must be >= 0")
    if k.sign == "positive" and x <= 0:
        raise where.error(f"{k.what} must be positive, got {shown}", f"give the {k.what} in {k.unit} (> 0)")
    si = "" if _same_number(shown, x) else f" (= {x:g} {k.unit} in SI)"
    raise where.error(f"{k.what} {shown}{si} is outside the range engsim computes reliably in double precision, "
                      f"{_range_text(k)}", f"check the value and its units ({limit})")


def check_count(n: int, what: str, limit_name: str, where: Where) -> None:
    """Refuse more than ``limits.<limit_name>`` items (a cost limit of the input side)."""
    limit = getattr(limits, limit_name)
    if n > limit:
        raise where.error(f"{n} {what} is more than the limit of {limit} ({_LIMITS_MODULE}.{limit_name})",
                          "split the model, or check the count")


_WHOLE = re.compile(r"^\d+\.?$")


def parse_count(text: str, what: str, limit_name: str, where: Where) -> int:
    """A count written as digits (Fortran may add a trailing ``.``), within its limit."""
    if not _WHOLE.match(text):
        raise where.error(f"{clip(text)} is not a whole number", f"give the number of {what} as an integer such as 4")
    digits = text.rstrip(".").lstrip("0") or "0"
    limit = getattr(limits, limit_name)
    if len(digits) > len(str(limit)):
        raise where.error(f"{digits[:12]}{'...' if len(digits) > 12 else ''} {what} is more than the limit of "
                          f"{limit} ({_LIMITS_MODULE}.{limit_name})", "check the count")
    n = int(digits)
    check_count(n, what, limit_name, where)
    return n


# ---- bodies and systems -----------------------------------------------------------------------------------

def check_body(body, where: Where) -> None:
    """Principal moments of inertia inside the magnitude range and resolvable against each other.

    (Positive definiteness and A + B >= C are the model's own checks:
    :class:`~engsim.model.system.RigidBody`.)
    """
    eig = np.linalg.eigvalsh(body.inertia_array)
    lo, hi = float(eig[0]), float(eig[-1])
    k = KINDS["inertia"]
    for x in (lo, hi):
        if not limits.MAGNITUDE_MIN <= x <= limits.MAGNITUDE_MAX:
            raise where.error(f"principal moment of inertia {x:.6g} {k.unit} (SI) is outside the range engsim "
                              f"computes reliably in double precision, {limits.MAGNITUDE_MIN:g} to "
                              f"{limits.MAGNITUDE_MAX:g} {k.unit}",
                              f"check the inertia and its units ({_LIMITS_MODULE}.MAGNITUDE_MIN/MAX)")
    if lo < limits.INERTIA_RATIO_MIN * hi:
        raise where.error(f"principal moments of inertia {lo:.3g} and {hi:.3g} {k.unit}: the smallest is below "
                          f"{limits.INERTIA_RATIO_MIN:g} of the largest, lost in round-off",
                          f"check the inertia ({_LIMITS_MODULE}.INERTIA_RATIO_MIN)")


#: A vector this close to unit length (or two this close to orthogonal) is taken as it is: a few ulps of
#: round-off in a written file, so normalizing is idempotent and a file reads back bit for bit.
EXACT_UNIT_TOL = 1e-15


def check_unit_vector(v, where: Where, what: str) -> tuple:
    """``v`` (3,) as a unit vector: normalized when within ``UNIT_TOL`` (1e-6) of unit length (left exactly
    as it is when its length is exactly 1, so a written file reads back bit for bit), else InputError."""
    from engsim.model.system import UNIT_TOL
    v = np.asarray(v, float)
    norm = float(np.sqrt(v @ v))
    if abs(norm - 1.0) > UNIT_TOL:
        raise where.error(f"{what} [{', '.join(f'{x:g}' for x in v)}] has length {norm:.9g}, not 1 "
                          f"(within {UNIT_TOL:g})",
                          "give a unit vector, to 7 or more significant digits (e.g. 0.7071068, not 0.7071)")
    return tuple(float(x) for x in (v if abs(norm - 1.0) <= EXACT_UNIT_TOL else v / norm))


def check_mount_axes(p, q, where: Where, mount: str, r=None) -> tuple:
    """A mount's compression ``p`` and lateral ``q`` axis vectors (unit within 1e-6, checked by the caller with
    :func:`check_unit_vector`): orthogonal within ``UNIT_TOL`` or InputError naming the mount and the angle
    between them; ``q`` made exactly orthogonal when it is not.  Returns (P, Q, R) with R = P x Q (a given
    ``r`` must agree with it within 1e-6).
    """
    from engsim.model.system import UNIT_TOL
    p, q = np.asarray(p, float), np.asarray(q, float)
    dot = float(p @ q)
    if abs(dot) > UNIT_TOL:
        angle = float(np.degrees(np.arccos(np.clip(dot, -1.0, 1.0))))
        raise where.error(f"mount {mount!r}: compression and lateral axes are {angle:.6g} degrees apart, not "
                          f"perpendicular (|cos| {abs(dot):.3g} > {UNIT_TOL:g})",
                          "give perpendicular compression and lateral unit vectors (fore_aft = compression x "
                          "lateral)")
    if abs(dot) > EXACT_UNIT_TOL:
        q = q - dot * p
        q = q / np.sqrt(q @ q)
    rr = np.cross(p, q)
    if r is not None and float(np.linalg.norm(np.asarray(r, float) - rr)) > UNIT_TOL:
        raise where.error(f"mount {mount!r}: fore_aft is not compression x lateral (right-handed)",
                          "leave fore_aft out (it is compression x lateral) or give compression x lateral")
    return tuple(float(x) for x in p), tuple(float(x) for x in q), tuple(float(x) for x in rr)


def check_system(system, where: Where, check=None) -> None:
    """Run ``check(system)`` (a model check that needs the analysis, handed in by the caller: the readers
    do not import it; ``engsim.read_input`` hands :func:`engsim.analysis.linear.check_system`, the singular
    stiffness test) and raise its :class:`~engsim.errors.ModelError` as an InputError located at ``where``.
    ``check`` None: nothing to check."""
    if check is None:
        return
    try:
        check(system)
    except ModelError as exc:
        raise where.error(exc.message, exc.hint) from None


def check_principal_axes(body, *, path, line):
    """Warn when the given principal-axis angles disagree with the inertia matrix (``line`` may be a callable)."""
    from engsim.model.orientation import principal_axes_mismatch_deg
    err = principal_axes_mismatch_deg(body.inertia_array, body.principal_angles_deg)
    if err > PRINCIPAL_AXES_TOLERANCE_DEG:
        line = line() if callable(line) else line
        warnings.warn(InputWarning(
            f"{path}:{line}: principal inertia axes: the given direction-cosine angles differ from the "
            f"principal axes of the inertia matrix by {err:.2f} deg (> {PRINCIPAL_AXES_TOLERANCE_DEG} deg); "
            "the inertia matrix is used"), stacklevel=3)
    return err
