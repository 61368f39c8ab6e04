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
           "KINDS", "scale_findings", "SCALE_RULE", "check_unit_vector", "check_mount_axes"]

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


def _warn_at(where: Where, text: str) -> None:
    """An :class:`~engsim.errors.InputWarning` ``FILE:LINE: FIELD: text`` (the reader's caller sees where)."""
    line = where.line
    warnings.warn(InputWarning(f"{where.path}{'' if line is None else f':{line}'}: {where.field}: {text}"),
                  stacklevel=4)


def _shown(v) -> str:
    return "[" + ", ".join(f"{x:g}" for x in v) + "]"


def _turn_deg(a, b) -> float:
    """The angle between the 3-vectors ``a`` and ``b``, degrees (atan2: accurate for tiny angles)."""
    return float(np.degrees(np.arctan2(np.linalg.norm(np.cross(a, b)), float(np.dot(a, b)))))


def check_unit_vector(v, where: Where, what: str, *, warn: bool = True) -> tuple:
    """``v`` (3,) as a unit vector: normalized when within ``AXIS_TOL`` (1e-3: a CAD export's 4 printed digits,
    ``[0.5, 0, 0.866]`` has length 0.99998) of unit length, else InputError.  Left exactly as it is when its
    length is within ``EXACT_UNIT_TOL`` of 1 (a written file reads back bit for bit); normalized silently
    within ``UNIT_TOL`` (1e-6, round-off of 7 digits), beyond it with an :class:`~engsim.errors.InputWarning`
    (``warn``) naming ``what``, the place and the correction (a length; the direction is kept: 0 degrees)."""
    from engsim.model.system import AXIS_TOL, UNIT_TOL
    v = np.asarray(v, float)
    norm = float(np.sqrt(v @ v))
    if not abs(norm - 1.0) <= AXIS_TOL:
        raise where.error(f"{what} {_shown(v)} has length {norm:.9g}, not 1 (within {AXIS_TOL:g})",
                          "give a unit vector, to 4 or more significant digits (e.g. [0.7071, 0, 0.7071])")
    if warn and abs(norm - 1.0) > UNIT_TOL:
        _warn_at(where, f"{what} {_shown(v)} has length {norm:.6g}: normalized to unit length (its direction "
                        "kept, a correction of 0 degrees)")
    return tuple(float(x) for x in (v if abs(norm - 1.0) <= EXACT_UNIT_TOL else v / norm))


def check_mount_axes(p, q, where: Where, mount: str, r=None, *, given=None) -> tuple:
    """A mount's compression ``p`` and lateral ``q`` axis vectors made an orthonormal, right-handed set.

    ``p`` and ``q`` are unit vectors (within ``AXIS_TOL`` of unit length, checked and normalized by the
    caller with :func:`check_unit_vector`); they must be perpendicular within ``AXIS_TOL`` (|cos| <= 1e-3,
    0.057 degrees: four-digit CAD data), else InputError naming the mount, the angle between them and the
    tolerance.  ``p`` is kept, ``q`` made exactly perpendicular to it (Gram-Schmidt), R = P x Q; a given
    ``r`` (normalized) must lie within ``AXIS_TOL`` of it and is replaced by it.  Returns (P, Q, R).

    A correction beyond ``UNIT_TOL`` (1e-6: round-off of 7 printed digits) is reported by one
    :class:`~engsim.errors.InputWarning` at ``where``, naming the mount, each vector's correction and the
    largest angle an axis turned (degrees).  ``given``: the vectors as written, (compression, lateral) or
    (compression, lateral, fore_aft), whose lengths and directions the warning measures (the caller then
    checks them with ``warn=False``); without it the warning measures ``p``, ``q``, ``r``.
    """
    from engsim.model.system import AXIS_TOL, UNIT_TOL
    p, q = np.asarray(p, float), np.asarray(q, float)
    dot = float(p @ q)
    if abs(dot) > AXIS_TOL:
        angle = float(np.degrees(np.arccos(np.clip(dot, -1.0, 1.0))))
        raise where.error(f"mount {mount!r}: compression and lateral axes are {angle:.6g} degrees apart, not "
                          f"perpendicular (|cos| {abs(dot):.3g}; the tolerance is {AXIS_TOL:g})",
                          "give perpendicular compression and lateral unit vectors (fore_aft = compression x "
                          "lateral)")
    q_unit = q
    if abs(dot) > EXACT_UNIT_TOL:
        q = q - dot * p
        q = q / np.sqrt(q @ q)
    rr = np.cross(p, q)
    if r is not None and not float(np.linalg.norm(np.asarray(r, float) - rr)) <= AXIS_TOL:
        raise where.error(f"mount {mount!r}: fore_aft is {_turn_deg(np.asarray(r, float), rr):.6g} degrees from "
                          f"compression x lateral (the tolerance is {AXIS_TOL:g})",
                          "leave fore_aft out (it is compression x lateral) or give compression x lateral")
    written = [np.asarray(v, float) for v in (given if given is not None else (p, q_unit))]
    if len(written) == 2 and r is not None:
        written.append(np.asarray(r, float))
    final = (p, q, rr)
    names = ("compression", "lateral", "fore_aft")
    parts, turns = [], []
    for k, (w, f) in enumerate(zip(written, final)):
        n = float(np.sqrt(w @ w))
        turn = _turn_deg(w, f)
        if abs(n - 1.0) <= UNIT_TOL and abs(np.radians(turn)) <= UNIT_TOL:
            continue
        turns.append(turn)
        what = names[k] + (f" (length {n:.6g}) normalized" if abs(n - 1.0) > UNIT_TOL else "")
        if k == 0:
            parts.append(f"{what}, its direction kept")
        elif abs(np.radians(turn)) > UNIT_TOL:
            parts.append(f"{what}{',' if abs(n - 1.0) > UNIT_TOL else ''} turned {turn:.3g} degrees "
                         + ("to be perpendicular to compression" if k == 1 else "to compression x lateral"))
        else:
            parts.append(f"{what}, its direction kept")
    if parts:
        _warn_at(where, f"mount {mount!r}: axes within {AXIS_TOL:g} of orthonormal, made orthonormal: "
                        + "; ".join(parts) + f" (the largest turn: {max(turns):.3g} degrees)")
    return tuple(float(x) for x in p), tuple(float(x) for x in q), tuple(float(x) for x in rr)


#: With an implausible scale (:func:`scale_findings`), a lowest omega^2 below this fraction of the largest is
#: refused as the unit slip it comes from (a C.G. or mount in mm in an SI file puts the rotations 1e6 times
#: stiffer than the translations): the spread the singularity test refused before it became a rank test with a
#: round-off tolerance, so such files keep their units error; a plausible model with stiff and soft directions
#: (spread down to the rank test's 1e-13) solves.
SCALE_SPREAD_RTOL = 1e-10


def check_system(system, where: Where, check=None, *, place=None, units_advice=None, mass_advice=None) -> None:
    """Run ``check(system)`` (a model check that needs the analysis, handed in by the caller: the readers
    do not import it; ``engsim.read_input`` hands :func:`engsim.analysis.linear.check_system`, the singular
    stiffness test) and raise its :class:`~engsim.errors.ModelError` as an InputError located at ``where``.
    ``check`` None: nothing to check.

    ``place(what, index, key)``: the :class:`Where` of a body's (``what`` "body", ``key`` "cg", "mass",
    "inertia") or a mount's (``what`` "mount", ``key`` "position") value: with it the model's scale is
    diagnosed (:func:`scale_findings`): a failed check is then located at the first implausible value (its
    file, line and field) and says to check the units, naming the other findings too; a model that passes
    gets an :class:`~engsim.errors.InputWarning` per finding.
    ``units_advice``: how this format selects its units (default: the TOML's ``units = "mm"``);
    ``mass_advice``: how it gives the mass (default: the TOML's ``mass`` in kg or ``weight`` in N).
    """
    findings = scale_findings(system) if place is not None else []
    mass_advice = mass_advice or _MASS_ADVICE
    advice = units_advice or 'check the units: units = "mm" reads mm, N/mm, kg*mm^2; SI (the default) is metres'
    try:
        if check is not None:
            if findings:  # the scale looks wrong: a frequency spread beyond SCALE_SPREAD_RTOL is the slip's sign
                try:
                    check(system, spread_rtol=SCALE_SPREAD_RTOL)
                except TypeError:  # a check without the option
                    check(system)
            else:
                check(system)
    except ModelError as exc:
        if not findings:
            raise where.error(exc.message, exc.hint) from None
        # the scale explains the failure: the error sits at the first implausible value's line
        (what, index, key, text), rest = findings[0], findings[1:]
        also = []
        for f_what, f_index, f_key, f_text in rest:
            w = place(f_what, f_index, f_key)
            also.append(f"{w.field}{'' if w.line is None else f' (line {w.line})'}: {f_text}")
        advice = mass_advice if all(f[2] == "mass" for f in findings) else advice
        raise place(what, index, key).error(
            f"{text}: the scale looks wrong ({exc.message})",
            f"{advice}" + (f"; also {'; '.join(also)}" if also else "") + f"; if the units are right: {exc.hint}"
        ) from None
    for what, index, key, text in findings:
        _warn_at(place(what, index, key), f"{text}; {mass_advice if key == 'mass' else advice}")


_MASS_ADVICE = "give the mass in kg (or the weight in N: weight = ...)"

#: The scale rule of :func:`scale_findings` (SI): bounds of a powertrain on its mounts.  A C.G. is "far"
#: from its mounts beyond CG_SPREAD_RATIO times their spread and CG_FAR_M; the mounts' spread is plausible
#: from SPREAD_MIN_M to SPREAD_MAX_M; a mount is an outlier beyond OUTLIER_RATIO times the median distance
#: of the mounts from their median point and OUTLIER_M; masses from MASS_MIN_KG to MASS_MAX_KG; radii of
#: gyration from GYRATION_MIN_M to GYRATION_MAX_M.
SCALE_RULE = {"CG_SPREAD_RATIO": 10.0, "CG_FAR_M": 2.0, "SPREAD_MIN_M": 2e-3, "SPREAD_MAX_M": 20.0,
              "OUTLIER_RATIO": 20.0, "OUTLIER_M": 2.0, "MASS_MIN_KG": 1.0, "MASS_MAX_KG": 50_000.0,
              "GYRATION_MIN_M": 2e-3, "GYRATION_MAX_M": 10.0}


def _median(a: np.ndarray) -> np.ndarray:
    """The median along the first axis, as np.median gives it (the mean of the two middle values of an even
    count), by a sort: np.median would import numpy.ma, a start-up cost of every command that reads a file."""
    s = np.sort(np.asarray(a, dtype=float), axis=0)
    n = s.shape[0]
    return 0.5 * (s[(n - 1) // 2] + s[n // 2])


def scale_findings(system) -> list:
    """What in ``system`` (SI) is implausible for a powertrain, as a length typed in the other unit system
    (mm in a file in metres, metres in a file in mm) or a mass in grams makes it: ``[(what, index, key,
    text)]``, ``what`` "body" or "mount", ``index`` its place in ``system.all_bodies`` / ``system.mounts``,
    ``key`` the value's key (cg, mass, inertia, position); empty when the scale is plausible.

    The rule (the bounds are :data:`SCALE_RULE`'s), designed to be robust rather than tight:

    - a body's C.G. is farther from the centroid ``c`` of its mounts (those carrying it or based on it) than
      10 times their spread ``S`` (the largest distance of one of them from ``c``) and than 2 m.  A real C.G.
      lies within about ``S`` of ``c`` (pendulum and rear-mounted layouts under 3 ``S``); a C.G. in mm in a
      file in metres is hundreds of "metres" away (``cg = [50, 0, 300]``: d / S ~ 1000).
    - a mount is farther from the median point of all the mounts (coordinate by coordinate, which one stray
      mount does not move) than 20 times the mounts' median distance from it and than 2 m: one position in
      the other unit system.
    - otherwise, the mounts spread over more than 20 m (every position in mm in a file in metres) or, two
      or more of them, less than 2 mm (positions in metres in a file in mm).
    - a mass outside 1 to 50,000 kg (kg in both unit systems: 180,000 is a mass in grams, or a weight).
    - a radius of gyration ``sqrt(largest principal moment / mass)`` outside 2 mm to 10 m (a powertrain's is
      0.1 to 1 m; an inertia in kg*mm^2 in a file in kg*m^2 makes it 1000 times larger, the reverse 1000
      times smaller).
    """
    R = SCALE_RULE
    out = []
    mounts = system.mounts
    pos = np.array([m.position for m in mounts], dtype=float).reshape(-1, 3)
    outlier = False
    if len(mounts) >= 3:
        r = np.linalg.norm(pos - _median(pos), axis=1)
        med = float(_median(r))
        i = int(np.argmax(r))
        if r[i] > R["OUTLIER_RATIO"] * med and r[i] > R["OUTLIER_M"]:
            outlier = True
            out.append(("mount", i, "position", f"mount {mounts[i].name!r} is {r[i]:.4g} m from the others "
                                                f"(they lie about {med:.3g} m from their median point)"))
    if not outlier and len(mounts) >= 2:
        spread = float(np.linalg.norm(pos - pos.mean(axis=0), axis=1).max())
        if spread > R["SPREAD_MAX_M"] or spread < R["SPREAD_MIN_M"]:
            out.append(("mount", 0, "position", f"the mounts lie up to {spread:.4g} m from their centroid (a "
                                                "powertrain's: centimetres to metres)"))
    for b_i, b in enumerate(system.all_bodies):
        own = [k for k, m in enumerate(mounts) if b.name in m.between]
        if own and not outlier:
            p = pos[own]
            c = p.mean(axis=0)
            spread = float(np.linalg.norm(p - c, axis=1).max())
            d = float(np.linalg.norm(np.asarray(b.cg, float) - c))
            if d > R["CG_SPREAD_RATIO"] * spread and d > R["CG_FAR_M"]:
                out.append(("body", b_i, "cg", f"the C.G. of {b.name!r} is {d:.4g} m from the centroid of its "
                                               "mounts" + (f", {d / spread:.3g} times their spread ({spread:.3g} "
                                                           "m)" if spread > 0 else "")))
        if not R["MASS_MIN_KG"] <= b.mass <= R["MASS_MAX_KG"]:
            out.append(("body", b_i, "mass", f"the mass of {b.name!r}, {b.mass:.6g} kg, is outside "
                                             f"{R['MASS_MIN_KG']:g} to {R['MASS_MAX_KG']:,.0f} kg (a mass is in kg "
                                             "in both unit systems)"))
        free_rot = [i for i in range(3) if b.free_mask[3 + i]]  # a point mass or held rotations: the free block
        rho = float(np.sqrt(max(np.linalg.eigvalsh(b.inertia_array[np.ix_(free_rot, free_rot)])[-1], 0.0) / b.mass)) \
            if free_rot else None
        if rho is not None and not R["GYRATION_MIN_M"] <= rho <= R["GYRATION_MAX_M"]:
            out.append(("body", b_i, "inertia", f"the inertia of {b.name!r} gives a radius of gyration of {rho:.3g} "
                                                "m (a powertrain's: 0.1 to 1 m; kg*mm^2 read as kg*m^2 makes it "
                                                "1000 times larger, the reverse 1000 times smaller)"))
    return out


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
