"""ENGSIM's legacy input file (thesis Appendix A, file ``INPUT.2``): reader and writer.

Layout
------
Sections in this order, each found by words in its header line (case is
ignored), followed by its numbers: free format, separated by any whitespace,
rows may wrap or share a line::

    header words                        numbers that follow
    --------------------------------    ---------------------------------------------
    "Engine weight"                     W (N); mass = W / 9.8 as ENGSIM did
    "C.G. coordinates"                  X Y Z of the C.G., global, m
    "Engine mount coordinates"          [n]  then n rows X Y Z, global, m
    "Mount stiffness"                   n rows: Kcompression Klateral Kfore/aft (N/m)
                                                ThetaX ThetaY ThetaZ (degrees)
    "moment of inertia"                 3 rows of 3: the PRODUCT-of-inertia form
                                        Ixx Ixy Ixz / Iyx Iyy Iyz / Izx Izy Izz (kg m^2)
                                        whose off-diagonals are +integral(x y dm);
                                        the tensor has their negatives
    "Direction cosine angles"           3 rows of 3 (optional): angles (deg) from each
                                        principal axis to X, Y, Z
    "viscous damping"                   n rows of 3 (N s/m)
    "structural damping"                n rows of 3 (N/m)
    "Number of cradle mounts"           nc (0 for no cradle)
    "Cradle mount coordinates"          nc rows X Y Z (when nc > 0)
    "Cradle stiffness"                  nc rows of 6: X Y Z rates (N/m), then three
                                        numbers the thesis does not define

What is accepted, strictly
--------------------------
The thesis sample (``engsim/examples/v6-diesel/INPUT.2``) has every section,
so every section is required except the direction-cosine angles (information
only: they are checked against the inertia matrix, never used) and the two
cradle sections when the count is 0.  A file cut short therefore lacks a
section or a row and is an error, never a smaller model; a file must end with
a line break (:func:`read_legacy`), so a cut inside the last number is an
error too.  Each section appears once, in the order above.

- Lines are split on ``\\n`` only (``\\r\\n`` also ends a line; form feed, vertical
  tab, U+0085, U+2028/9 inside a line are whitespace and never shift a line number).
- A line is blank, a comment (first character ``*``: filler lines, the ``**``
  continuation of a header; or ``(``, a stray header continuation such as
  ``(N/M)``, which must hold no number), a section header, or a row of numbers
  (first character a digit, sign or point, or a NaN/Inf word, refused later).
  Any other line (text in the first column of a data row, an unknown header)
  is an error at that line.
- Numbers are Fortran's: ``.21``, ``223667.``, ``1.5E3``, ``1.5D3``; NaN, infinity,
  values that overflow double precision (``1e309``, ``1D999``) and values
  outside the ranges of :mod:`engsim.io.limits` are errors naming their line and field.
- Counts: the count after "Engine mount coordinates" is optional (``**`` in its
  place, as in the scanned listing): when given it is a whole number alone on
  the section's first line and must match the rows that follow; the cradle
  count may be ``**`` only when the cradle rows follow (it is then their
  number).  A count of 0 with cradle rows, or rows missing, is an error.
- Every section must hold exactly its rows: too few numbers name the missing
  field, too many the first extra; a token that is not a number is named
  by its own line and field.

Mount names are not part of this format: mounts read from it are named
``mount1``, ``mount2``, ...

One body
--------
The format describes one rigid body, the engine, on mounts to ground.  Its
cradle sections give the cradle mounts' positions and rates but no cradle mass
or inertia, so a legacy file is analysed as the engine alone and the cradle
data are kept unmodelled in :attr:`EngineSystem.cradle
<engsim.model.system.EngineSystem>` (:class:`~engsim.model.system.CradleMount`)
for the round trip; ``engsim convert`` writes them as TOML ``[[cradle]]``
entries.  The thesis does not say what the last three numbers of a
"Cradle stiffness" row mean (the sample gives 0 0 0); by analogy with the
mount stiffness rows (three rates, then THETAX THETAY THETAZ) they are
presumably orientation angles in degrees.  They are read, kept and written
back as they are, never used, and not unit-converted by the TOML ``mm``
units.  To model the cradle, give it mass properties in a TOML file (README,
"Several bodies: the engine on its cradle").  :func:`format_legacy` refuses a
system with more than one body, or a mount that is not between ground and
the engine, rather than drop them.
"""

from __future__ import annotations

import re
from bisect import bisect_right
from itertools import accumulate
from pathlib import Path

import numpy as np

from engsim.errors import ModelError, OptionError
from engsim.io.validate import (Where, check_body, check_count, check_principal_axes, check_system, check_values,
                                 clip, parse_count, read_input_text, split_lines)
from engsim.model.orientation import mount_rotation
from engsim.model.system import (DEFAULT_STATIC_RATIO, GROUND, STANDARD_GRAVITY_ENGSIM, CradleMount, EngineSystem,
                                 Mount, RigidBody)

__all__ = ["read_legacy", "parse_legacy", "write_legacy", "format_legacy", "check_legacy", "TOML_HINT",
           "LEGACY_AXES_TOL"]


_NUM = r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eEdD][+-]?\d+)?"
_NUMBER = re.compile(rf"^{_NUM}$")
_NOT_NUMBER_CHAR = re.compile(r"[^0-9eE+\-. ]")
_NONFINITE = re.compile(r"^[+-]?(nan|inf|infinity)$", re.IGNORECASE)
_NUMSTART = frozenset("+-.0123456789")
_COUNT = re.compile(r"^\d+\.?$")

# key, words that identify the header, the header as the thesis sample writes it, short name, need
_SECTIONS = (
    ("weight", ("engine weight",), "Engine weight. (Newtons)", "weight", "required"),
    ("cg", ("c.g. coordinates",), "Engine C.G. coordinates. (Meters) (X Y Z)", "C.G. coordinates", "required"),
    ("mount_coords", ("mount coordinates",),
     "Engine mount coordinates. (Meters) (X Y Z mount 1, X Y Z mount 2 etc.)", "mount coordinates", "required"),
    ("mount_stiffness", ("mount stiffness",), "Mount Stiffness.", "mount stiffness", "required"),
    ("inertia", ("moment of inertia",), "Engine mass moment of inertia matrix. (N-M-SEC2)", "inertia matrix",
     "required"),
    ("principal", ("direction cosine",), "Direction Cosine Angles to Principal Inertia Axis (Degrees)",
     "principal axis angles", "optional"),
    ("viscous", ("viscous damping",), "Mount viscous damping. Compression Lateral Fore/Aft (N-sec/M)",
     "viscous damping", "required"),
    ("structural", ("structural damping",), "Mount structural damping. Compression Lateral Fore/Aft (N/M)",
     "structural damping", "required"),
    ("cradle_count", ("number of cradle",), "Number of cradle mounts. (enter 0 for no cradle)",
     "number of cradle mounts", "required"),
    ("cradle_coords", ("cradle mount coordinates",),
     "Cradle mount coordinates. (Meters) (X Y Z mount 1, X Y Z mount 2 etc.)", "cradle mount coordinates", "cradle"),
    ("cradle_stiffness", ("cradle stiffness",), "Cradle stiffness (N/M) (X Y Z mount 1,X Y Z mount 2 etc.)",
     "cradle stiffness", "cradle"),
)
_ORDER = {s[0]: i for i, s in enumerate(_SECTIONS)}
_HEADER = {s[0]: s[2] for s in _SECTIONS}
_SHORT = {s[0]: s[3] for s in _SECTIONS}
# header matching: the more specific words first (a cradle header also says "mount coordinates")
_MATCH = sorted(((s[0], s[1]) for s in _SECTIONS), key=lambda s: not s[0].startswith("cradle"))
_ORDER_TEXT = ("weight, C.G. coordinates, mount coordinates, mount stiffness, inertia matrix, [direction cosine "
               "angles], viscous damping, structural damping, number of cradle mounts, [cradle mount coordinates, "
               "cradle stiffness]")

#: A mount given by axis vectors is written as its angles (repr: they read back exactly); the rotation
#: rebuilt from them differs from the axes by round-off, ~1e-16, for well-conditioned angles.  Beyond 1e-12
#: (near THETAY = +-90 degrees, where the split into three angles is ill-conditioned) the legacy file would
#: hold another orientation than the axes, so it is refused.
LEGACY_AXES_TOL = 1e-12

_XYZ = ("X", "Y", "Z")
_PQR = ("compression", "lateral", "fore/aft")
_ANG = ("THETAX", "THETAY", "THETAZ")


class _Section:
    __slots__ = ("key", "line", "rows", "_starts", "_tokens")

    def __init__(self, key, line):
        self.key, self.line, self.rows = key, line, []  # rows: (line number, [tokens])
        self._starts = self._tokens = None

    @property
    def tokens(self) -> list:
        if self._tokens is None:
            self._tokens = [t for _, ts in self.rows for t in ts]
        return self._tokens

    def line_of(self, k: int) -> int:
        """Line of the section's k-th number (its header's line when it has none)."""
        if not self.rows:
            return self.line
        if self._starts is None:
            self._starts = list(accumulate(len(ts) for _, ts in self.rows))
        return self.rows[min(bisect_right(self._starts, k), len(self.rows) - 1)][0]


class _Reader:
    def __init__(self, text: str, path: str):
        self.path = path
        self.sections: dict[str, _Section] = {}
        self.order: list[_Section] = []
        self.n_lines = 0
        self._scan(text)

    def where(self, line=None, fld=""):
        return Where(self.path, line, fld)

    def err(self, msg, line=None, fld="", hint=""):
        return self.where(line, fld).error(msg, hint)

    def _scan(self, text):
        current = None
        lines = split_lines(text)
        self.n_lines = len(lines) - 1 if lines and lines[-1] == "" else len(lines)
        for no, raw in enumerate(lines, start=1):
            line = raw.strip()
            if not line or line[0] == "*":
                continue  # blank, filler or comment (also '**' in place of a count)
            tokens = line.split()
            first = tokens[0]
            if first[0] in _NUMSTART or _NONFINITE.match(first):
                if current is None:
                    raise self.err("numbers before any section header", no, "section header",
                                   "start the file with a header such as 'Engine weight. (Newtons)'")
                current.rows.append((no, tokens))
                continue
            if line[0] == "(":
                if any(_NUMBER.match(t.strip("(),")) for t in tokens):
                    raise self.err(f"a line in brackets holds numbers ({clip(line)})", no,
                                   _SHORT[current.key] if current else "section header",
                                   "write data rows as plain numbers; start a comment line with *")
                continue  # a stray header continuation such as '(N/M)'
            low = " ".join(tokens).lower()  # header words are separated by any whitespace
            key = next((k for k, words in _MATCH if any(w in low for w in words)), None)
            if key is None:
                raise self.err(f"{clip(first)} is not a number, and the line is not a section header "
                               f"({clip(line)})", no, _SHORT[current.key] if current else "section header",
                               "a data row holds numbers only; start a comment line with *; section headers are "
                               "found by their words, e.g. 'Mount Stiffness.'")
            if key in self.sections:
                raise self.err(f"section appears twice (first on line {self.sections[key].line})", no,
                               _SHORT[key], "remove one of the two")
            current = self.sections[key] = _Section(key, no)
            self.order.append(current)

    def check_layout(self):
        """Every required section present, in the order of the thesis sample."""
        for a, b in zip(self.order, self.order[1:]):
            if _ORDER[b.key] < _ORDER[a.key]:
                raise self.err(f"section {_HEADER[b.key]!r} comes after {_HEADER[a.key]!r} (line {a.line})", b.line,
                               _SHORT[b.key], f"keep the sections in the order of the thesis sample: {_ORDER_TEXT}")
        for key, need in ((s[0], s[4]) for s in _SECTIONS):
            if need != "required" or key in self.sections:
                continue
            later = [s for s in self.order if _ORDER[s.key] > _ORDER[key]]
            if later:
                raise self.err(f"missing section {_HEADER[key]!r} (expected before {_HEADER[later[0].key]!r})",
                               later[0].line, _SHORT[key], f"add a line '{_HEADER[key]}' followed by its numbers")
            raise self.err(f"missing section {_HEADER[key]!r}: the file ends at line {self.n_lines}, so it may be "
                           "cut short", self.n_lines, _SHORT[key],
                           f"add a line '{_HEADER[key]}' followed by its numbers, or restore the end of the file")

    def floats(self, sec, toks, offset, names, width):
        """The numbers ``toks`` (the section's tokens from ``offset``) as floats; a token that is not one is an error."""
        joined = " ".join(toks).replace("d", "e").replace("D", "e")
        if not _NOT_NUMBER_CHAR.search(joined):
            try:  # with only these characters, float() accepts exactly the Fortran numbers of _NUMBER
                return np.array(joined.split(), dtype=float)
            except ValueError:
                pass
        for k, t in enumerate(toks):
            if not (_NUMBER.match(t) or _NONFINITE.match(t)):
                raise self.err(f"{clip(t)} is not a number", sec.line_of(offset + k), names(k // width, k % width),
                               "write a number such as 44733. or .21 or 1.5E3")
        return np.array([float(t) for t in joined.split()], dtype=float)  # NaN/Inf words: refused by the range check

    def rows(self, sec, nrows, width, names, offset=0):
        """``nrows`` rows of ``width`` numbers from the section's tokens after ``offset``; ``names(i, j)`` names a field."""
        toks = sec.tokens[offset:] if offset else sec.tokens
        want = nrows * width
        if len(toks) < want:
            last = sec.line_of(offset + len(toks) - 1) if toks else sec.line
            raise self.err(f"expected {nrows} row(s) of {width} numbers ({want}), found {len(toks)}",
                           last, names(len(toks) // width, len(toks) % width),
                           "complete the missing values or fix the count")
        if len(toks) > want:
            raise self.err(f"more numbers than expected ({len(toks)} for {nrows} row(s) of {width})",
                           sec.line_of(offset + want), _SHORT[sec.key], "remove the extra values or fix the count")
        vals = self.floats(sec, toks, offset, names, width).reshape(nrows, width)
        return vals

    def check(self, sec, vals, cols, kind, names, offset=0):
        """The columns ``cols`` of ``vals`` (rows of the section) are values of ``kind``."""
        width = vals.shape[1]
        sub = vals[:, list(cols)]

        def item(k):
            i, j = divmod(k, len(cols))
            tok = offset + i * width + cols[j]
            return self.where(sec.line_of(tok), names(i, cols[j])), sec.tokens[tok]
        check_values(sub, kind, item)

    def count_at_start(self, sec, what, limit_name):
        """``(n, offset)``: the count alone on the section's first line, when there is one."""
        first_line = sec.rows[0][1] if sec.rows else []
        if len(first_line) == 1 and (_COUNT.match(first_line[0]) or len(sec.tokens) % 3 == 1):
            return parse_count(first_line[0], what, limit_name, self.where(sec.rows[0][0], f"number of {what}")), 1
        return None, 0


#: How this format's units are, for the scale diagnosis (:func:`engsim.io.validate.scale_findings`).
_UNITS_ADVICE = ("check the units: a legacy (INPUT.2) file is in SI (metres, N/m, kg*m^2); give every length in "
                 "metres (a file in mm can be a TOML file with units = \"mm\")")


def parse_legacy(text: str, *, path: str = "<input>", check=None) -> EngineSystem:
    """Parse the text of an ENGSIM input file into an :class:`EngineSystem`.

    Raises
    ------
    InputError
        With file, line and field, for every malformed or non-physical input
        (the rules: module docstring, "What is accepted, strictly").
    """
    r = _Reader(text, path)
    r.check_layout()
    sec = r.sections

    wsec = sec["weight"]
    w = r.rows(wsec, 1, 1, lambda i, j: "weight")
    r.check(wsec, w, (0,), "weight", lambda i, j: "weight")
    weight = float(w[0, 0])
    mass = weight / STANDARD_GRAVITY_ENGSIM
    check_values([mass], "mass", lambda k: (r.where(wsec.line_of(0), "weight"), f"{mass:g} (weight / 9.8)"))

    csec = sec["cg"]
    cg = r.rows(csec, 1, 3, lambda i, j: f"C.G. {_XYZ[j]} coordinate")
    r.check(csec, cg, (0, 1, 2), "length", lambda i, j: f"C.G. {_XYZ[j]} coordinate")

    msec = sec["mount_coords"]
    if not msec.tokens:
        raise r.err("no mount coordinates", msec.line, "mount coordinates", "give one row X Y Z per mount")
    n, off = r.count_at_start(msec, "mounts", "MAX_MOUNTS")
    rest = len(msec.tokens) - off
    if n is not None:
        if rest != 3 * n:
            raise r.err(f"the count line says {n} mounts but {rest / 3:g} rows of X Y Z follow", msec.rows[0][0],
                        "number of mounts", "fix the count or the rows")
    elif rest % 3:
        raise r.err(f"{rest} numbers is not a whole number of X Y Z rows", msec.line_of(rest - 1),
                    "mount coordinates", "give three coordinates per mount")
    else:
        n = rest // 3
        check_count(n, "mounts", "MAX_MOUNTS", r.where(msec.line, "mount coordinates"))
    if n == 0:
        raise r.err("the count says 0 mounts", msec.rows[0][0], "number of mounts", "give at least one mount")
    pos_names = lambda i, j: f"mount {i + 1} {_XYZ[j]} coordinate"  # noqa: E731
    pos = r.rows(msec, n, 3, pos_names, off)
    r.check(msec, pos, (0, 1, 2), "length", pos_names, off)

    ssec = sec["mount_stiffness"]
    st_names = lambda i, j: f"mount {i + 1} {(_PQR[j] + ' rate') if j < 3 else _ANG[j - 3] + ' angle'}"  # noqa: E731
    stiff = r.rows(ssec, n, 6, st_names)
    r.check(ssec, stiff, (0, 1, 2), "rate", st_names)
    r.check(ssec, stiff, (3, 4, 5), "angle", st_names)

    isec = sec["inertia"]
    in_names = lambda i, j: f"inertia row {i + 1} column {j + 1}"  # noqa: E731
    inertia_in = r.rows(isec, 3, 3, in_names)
    r.check(isec, inertia_in, (0, 1, 2), "inertia", in_names)
    principal = None
    psec = sec.get("principal")
    if psec is not None:
        pr_names = lambda i, j: f"principal axis {i + 1} angle to {_XYZ[j]}"  # noqa: E731
        principal = r.rows(psec, 3, 3, pr_names)
        r.check(psec, principal, (0, 1, 2), "angle", pr_names)

    damping = {}
    for key, what in (("viscous", "viscous"), ("structural", "structural")):
        d_names = lambda i, j, what=what: f"mount {i + 1} {_PQR[j]} {what} damping"  # noqa: E731
        damping[key] = r.rows(sec[key], n, 3, d_names)
        r.check(sec[key], damping[key], (0, 1, 2), key, d_names)

    cradle = _cradle(r)

    mounts = []
    for i in range(n):
        mounts.append(_model(r, lambda i=i: Mount(position=pos[i], rates=stiff[i, :3], angles_deg=stiff[i, 3:],
                                                   viscous=damping["viscous"][i],
                                                   structural=damping["structural"][i], name=f"mount{i + 1}"),
                             ssec.line_of(6 * i), f"mount {i + 1}"))

    tensor = -inertia_in.copy()
    np.fill_diagonal(tensor, np.diag(inertia_in))
    body = _model(r, lambda: RigidBody(mass=mass, inertia=tensor, cg=cg[0], principal_angles_deg=principal),
                  isec.line, "inertia matrix")
    check_body(body, r.where(isec.line, "inertia matrix"))
    system = _model(r, lambda: EngineSystem(body=body, mounts=tuple(mounts), gravity=STANDARD_GRAVITY_ENGSIM,
                                            title=Path(path).name, cradle=tuple(cradle)),
                    msec.line, "mounts")
    places = {"cg": (csec.line_of(0), "C.G."), "mass": (wsec.line_of(0), "weight"),
              "inertia": (isec.line, "inertia matrix")}

    def place(what, index, key):
        """Where a value of the scale diagnosis is (:func:`engsim.io.validate.scale_findings`)."""
        if what == "mount":
            return r.where(msec.line_of(off + 3 * index), f"mount {index + 1} coordinates")
        return r.where(*places[key])

    check_system(system, r.where(msec.line, "mounts"), check, place=place, units_advice=_UNITS_ADVICE,
                 mass_advice="give the weight in N (the mass is weight / 9.8 kg)")
    if principal is not None:
        check_principal_axes(system.body, path=path, line=psec.line)
    return system


def _cradle(r) -> list:
    """The cradle mounts: count, then coordinates and stiffness rows (none when the count is 0)."""
    csec = r.sections["cradle_count"]
    ccoords, cstiff = r.sections.get("cradle_coords"), r.sections.get("cradle_stiffness")
    toks = csec.tokens
    if len(toks) > 1:
        raise r.err("the cradle count line holds more than one number", csec.line_of(1), "number of cradle mounts",
                    "give the count alone on its line, the coordinates under 'Cradle mount coordinates'")
    if toks:
        nc = parse_count(toks[0], "cradle mounts", "MAX_MOUNTS", r.where(csec.line_of(0), "number of cradle mounts"))
    else:  # '**' in place of the count: the rows that follow give it
        if ccoords is None or not ccoords.tokens:
            raise r.err("no number of cradle mounts", csec.line, "number of cradle mounts",
                        "give 0 for no cradle, or the number of cradle mounts")
        if len(ccoords.tokens) % 3:
            raise r.err(f"{len(ccoords.tokens)} numbers is not a whole number of X Y Z rows",
                        ccoords.line_of(len(ccoords.tokens) - 1), "cradle mount coordinates",
                        "give three coordinates per cradle mount")
        nc = len(ccoords.tokens) // 3
        check_count(nc, "cradle mounts", "MAX_MOUNTS", r.where(ccoords.line, "cradle mount coordinates"))
    if nc == 0:
        for s in (ccoords, cstiff):
            if s is not None and s.tokens:
                raise r.err(f"the count says 0 cradle mounts but {len(s.tokens)} numbers follow in "
                            f"{_HEADER[s.key]!r}", s.line_of(0), "number of cradle mounts",
                            "give the number of cradle mounts, or remove the rows")
        return []
    if ccoords is None or cstiff is None:
        raise r.err(f"{nc} cradle mounts announced but their coordinates or stiffness section is missing",
                    csec.line_of(0), "cradle",
                    "add the 'Cradle mount coordinates' and 'Cradle stiffness' sections or give 0")
    cp_names = lambda i, j: f"cradle mount {i + 1} {_XYZ[j]} coordinate"  # noqa: E731
    ck_names = lambda i, j: f"cradle mount {i + 1} stiffness value {j + 1}"  # noqa: E731
    cpos = r.rows(ccoords, nc, 3, cp_names)
    r.check(ccoords, cpos, (0, 1, 2), "length", cp_names)
    ck = r.rows(cstiff, nc, 6, ck_names)
    r.check(cstiff, ck, (0, 1, 2), "rate", ck_names)
    r.check(cstiff, ck, (3, 4, 5), "value", ck_names)
    return [_model(r, lambda i=i: CradleMount(position=cpos[i], stiffness=ck[i]), cstiff.line_of(6 * i),
                   f"cradle mount {i + 1}") for i in range(nc)]


def _model(r, build, line, fld):
    try:
        return build()
    except ModelError as exc:
        raise r.err(exc.message, line, fld, exc.hint) from None


def read_legacy(path, *, check=None) -> EngineSystem:
    """Read an ENGSIM input file (see :func:`parse_legacy`; the file checks: :func:`engsim.io.validate.read_input_text`;
    ``check``: :func:`engsim.io.validate.check_system`)."""
    return parse_legacy(read_input_text(path, utf8=False), path=str(path), check=check)


def _num(v: float) -> str:
    return repr(float(v))


def _weight_text(mass: float) -> str:
    """Shortest weight text that reads back to exactly ``mass`` (mass = W / 9.8)."""
    w = mass * STANDARD_GRAVITY_ENGSIM
    for cand in (w, np.nextafter(w, np.inf), np.nextafter(w, -np.inf)):
        if float(repr(float(cand))) / STANDARD_GRAVITY_ENGSIM == mass:
            return repr(float(cand))
    return repr(w)  # pragma: no cover - no neighbour round-trips (not seen)


def format_legacy(system: EngineSystem) -> str:
    """The text of an ENGSIM input file for ``system`` (ENGSIM's NEW INPUT FILE).

    The weight is written as ``mass * 9.8`` (the format's convention), numbers
    in shortest round-trip form, so ``parse_legacy(format_legacy(s))`` gives
    back the same mounts and body exactly.  Mount names, the title and a
    gravity other than 9.8 are not part of this format.

    Raises
    ------
    OptionError
        If ``system`` has more than one body, or a mount that is not between
        ground and the engine: the format holds one body on ground mounts.
    ModelError
        If ``system`` holds what the format cannot (:func:`check_legacy`):
        it is refused, never dropped.
    """
    check_legacy(system)
    b = system.body
    products = -np.array(b.inertia)
    np.fill_diagonal(products, np.diag(np.array(b.inertia)))
    out = ["*****************", "Engine weight. (Newtons)", _weight_text(b.mass),
           "Engine C.G. coordinates. (Meters) (X Y Z)", " ".join(map(_num, b.cg)),
           "*****************",
           "Engine mount coordinates. (Meters) (X Y Z mount 1, X Y Z mount 2 etc.)",
           str(system.n_mounts)]
    out += [" ".join(map(_num, m.position)) for m in system.mounts]
    out += ["Mount Stiffness.", "** Compression Lateral Fore/Aft (N/m) ThetaX ThetaY ThetaZ (Degrees)"]
    out += [" ".join(map(_num, m.rates + m.angles_deg)) for m in system.mounts]
    out += ["*************", "Engine mass moment of inertia matrix. (N-M-SEC2)"]
    out += [" ".join(map(_num, row)) for row in products]
    if b.principal_angles_deg is not None:
        out += ["Direction Cosine Angles to Principal Inertia Axis (Degrees)"]
        out += [" ".join(map(_num, row)) for row in b.principal_angles_deg]
    out += ["*************", "Mount viscous damping. Compression Lateral Fore/Aft (N-sec/M)"]
    out += [" ".join(map(_num, m.viscous)) for m in system.mounts]
    out += ["Mount structural damping. Compression Lateral Fore/Aft (N/M)"]
    out += [" ".join(map(_num, m.structural)) for m in system.mounts]
    out += ["Number of cradle mounts. (enter 0 for no cradle)", str(len(system.cradle))]
    if system.cradle:
        out += ["Cradle mount coordinates. (Meters) (X Y Z mount 1, X Y Z mount 2 etc.)"]
        out += [" ".join(map(_num, c.position)) for c in system.cradle]
        out += ["Cradle stiffness (N/M) (X Y Z mount 1,X Y Z mount 2 etc.)"]
        out += [" ".join(map(_num, c.stiffness)) for c in system.cradle]
    return "\n".join(out) + "\n"


#: The hint of :func:`check_legacy`'s refusals (the command line says it with its own option).
TOML_HINT = "write it as TOML instead (engsim.write_input(system, 'OUT.toml'))"


def check_legacy(system: EngineSystem) -> None:
    """Refuse (OptionError, ModelError: one line and a hint) a system that an ENGSIM input file cannot hold.

    The format is ENGSIM's frame (Z up, the crank along +Y), one body on ground mounts given by three
    angles, no static ratio (ENGSIM asks for one at run time, 1.4 by default), a gravity of 9.8 (mass =
    weight / 9.8), and no force-deflection curves, deflection limits, rotational rates (the legacy format holds
    translational rates only), load cases or preload stiffness.
    Names and the title are not numbers of the model and are not kept.
    """
    what = f"{system.title!r}: " if system.title else ""
    hint = TOML_HINT

    def refuse(text, fld):
        raise ModelError(f"{what}the legacy format {text}", field=fld, hint=hint)

    for b in system.all_bodies:
        if b.is_reduced:
            refuse(f"holds bodies with all six DOF only; body {b.name!r} has dofs = {list(b.dofs)}", f"{b.name}.dofs")
    _check_one_body(system)

    if system.up != (0.0, 0.0, 1.0):
        refuse(f"is ENGSIM's frame with Z up; this system has up = {list(system.up)}", "up")
    if system.crank_axis != (0.0, 1.0, 0.0):
        refuse(f"is ENGSIM's frame with the crank along +Y; this system has crank_axis = {list(system.crank_axis)}",
               "crank_axis")
    if system.gravity != STANDARD_GRAVITY_ENGSIM:
        refuse(f"has gravity {STANDARD_GRAVITY_ENGSIM:g} m/s^2 (mass = weight / {STANDARD_GRAVITY_ENGSIM:g}); "
               f"this system has gravity = {system.gravity:g}", "gravity")
    if system.static_ratio not in (None, DEFAULT_STATIC_RATIO):
        refuse(f"has no static ratio (ENGSIM's {DEFAULT_STATIC_RATIO:g} at run time); this system has "
               f"static_ratio = {system.static_ratio:g}", "static_ratio")
    for m in system.mounts:
        if m.static_ratio is not None:  # even 1.4: a mount's own (or static_rates') ratio is kept under --ratio
            refuse(f"has no per-mount static ratio; mount {m.name!r} has its own (static_ratio = "
                   f"{m.static_ratio:g}, or static_rates), which a command's --ratio would then replace",
                   f"{m.name}.static_ratio")
        if any(c is not None for c in m.curves):
            refuse(f"has no force-deflection curves; mount {m.name!r} has curves", f"{m.name}.curves")
        if any(lim is not None for lim in m.limits):
            refuse(f"has no deflection limits; mount {m.name!r} has limits", f"{m.name}.limits")
        if getattr(m, "has_rotational", False):
            refuse(f"holds translational rates only; mount {m.name!r} has rotational rates or damping",
                   f"{m.name}.rotational_rates")
        if getattr(m, "has_dynamic", False):  # issue 12
            refuse(f"has no frequency-dependent mounts; mount {m.name!r} has [mounts.dynamic]", f"{m.name}.dynamic")
        if m.axes is not None:
            gap = float(np.abs(mount_rotation(m.angles_deg) - m.rotation).max())
            if gap > LEGACY_AXES_TOL:
                refuse(f"gives a mount's orientation as three angles, which hold mount {m.name!r}'s axes only to "
                       f"{gap:.1e} (more than {LEGACY_AXES_TOL:g}: angles near THETAY = +-90 degrees)",
                       f"{m.name}.axes")
    if system.load_cases:
        refuse(f"has no load cases; this system has {len(system.load_cases)} "
               f"({', '.join(system.load_case_names)})", "load_cases")
    if getattr(system, "preload_stiffness", None) is not None:
        refuse("has no preload stiffness (an operating point's linear model)", "preload_stiffness")
    if getattr(system, "points", ()):
        raise ModelError(f"{what}the legacy format holds no named points; this system has {len(system.points)} "
                         f"({', '.join(p.name for p in system.points)})", field="points", hint=hint)


def _check_one_body(system: EngineSystem) -> None:
    what = f"{system.title!r}: " if system.title else ""
    if system.bodies:
        raise OptionError(
            f"{what}the legacy format holds one body (the engine on mounts to ground), this system has "
            f"{system.n_bodies} ({', '.join(system.body_names)}); write it as TOML instead")
    for m in system.mounts:
        if m.between != (GROUND, system.body.name):
            raise OptionError(
                f"{what}the legacy format holds one body on mounts to ground, mount {m.name!r} is between "
                f"{m.base!r} and {m.carried!r}; write it as TOML instead")


def write_legacy(system: EngineSystem, path) -> None:
    """Write ``system`` as an ENGSIM input file, atomically (nothing is written on an error)."""
    from engsim.io.atomic import write_text_atomic  # (tempfile, random: only when a file is written)
    write_text_atomic(path, format_legacy(system))
