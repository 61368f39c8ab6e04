"""ENGSIM's legacy input file (thesis Appendix A, file ``INPUT.2``): reader and writer.

Layout
------
A sequence of sections, each found by words in its header line (case is
ignored), followed by numbers, free-format, any whitespace, rows may wrap::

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
    "viscous damping"                   n rows of 3 (optional, N s/m)
    "structural damping"                n rows of 3 (optional, N/m)
    "Number of cradle mounts"           nc (optional)
    "Cradle mount coordinates"          nc rows X Y Z
    "Cradle stiffness"                  nc rows of 6: X Y Z rates (N/m), then three
                                        numbers the thesis does not define

Tolerated: lines of ``*`` (filler), a ``**`` line in place of a count, header
continuation lines starting with ``*`` or any other text, Fortran numbers
(``.21``, ``223667.``, ``1.5E3``, ``1.5D3``).  The optional count line after
"Engine mount coordinates" is a single integer; when present it must match
the rows that follow.  Mount names are not part of this format: mounts read
from it are named ``mount1``, ``mount2``, ...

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
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from engsim.errors import InputError, ModelError, OptionError
from engsim.io._atomic import write_text_atomic
from engsim.io._checks import check_principal_axes, check_system
from engsim.model.system import GROUND, STANDARD_GRAVITY_ENGSIM, CradleMount, EngineSystem, Mount, RigidBody

__all__ = ["read_legacy", "parse_legacy", "write_legacy", "format_legacy"]


_NUMBER = re.compile(r"^[+-]?(\d+\.?\d*|\.\d+)([eEdD][+-]?\d+)?$")
_NONFINITE = re.compile(r"^[+-]?(nan|inf|infinity)$", re.IGNORECASE)

# (key, words that identify the header); order matters: more specific first.
_HEADERS = [
    ("cradle_count", ("number of cradle",)),
    ("cradle_coords", ("cradle mount coordinates",)),
    ("cradle_stiffness", ("cradle stiffness",)),
    ("weight", ("engine weight",)),
    ("cg", ("c.g. coordinates",)),
    ("mount_coords", ("mount coordinates",)),
    ("mount_stiffness", ("mount stiffness",)),
    ("inertia", ("moment of inertia",)),
    ("principal", ("direction cosine",)),
    ("viscous", ("viscous damping",)),
    ("structural", ("structural damping",)),
]
_REQUIRED = {"weight": "Engine weight. (Newtons)",
             "cg": "Engine C.G. coordinates. (Meters) (X Y Z)",
             "mount_coords": "Engine mount coordinates. (Meters) (X Y Z mount 1, X Y Z mount 2 etc.)",
             "mount_stiffness": "Mount Stiffness.",
             "inertia": "Engine mass moment of inertia matrix. (N-M-SEC2)"}

_XYZ = ("X", "Y", "Z")
_PQR = ("compression", "lateral", "fore/aft")
_ANG = ("THETAX", "THETAY", "THETAZ")


@dataclass
class _Section:
    key: str
    line: int
    tokens: list = field(default_factory=list)  # (text, line)


class _Reader:
    def __init__(self, text: str, path: str):
        self.path = path
        self.sections: dict[str, _Section] = {}
        self._split(text)

    def err(self, msg, line=None, fld="", hint=""):
        return InputError(msg, path=self.path, line=line, field=fld, hint=hint)

    def _split(self, text):
        current = None
        for no, raw in enumerate(text.splitlines(), start=1):
            line = raw.strip()
            if not line or set(line) <= {"*"}:
                continue
            tokens = line.split()
            first = tokens[0]
            if first[0] in "+-.0123456789" or _NONFINITE.match(first):
                if current is None:
                    raise self.err("numbers before any section header", no,
                                   hint="start the file with a header such as 'Engine weight. (Newtons)'")
                current.tokens.extend((t, no) for t in tokens)
                continue
            low = line.lower()
            key = next((k for k, words in _HEADERS if any(w in low for w in words)), None)
            if key is None:
                continue  # header continuation or free text
            if key in self.sections:
                raise self.err(f"section appears twice (first on line {self.sections[key].line})", no,
                               fld=key, hint="remove one of the two")
            current = self.sections[key] = _Section(key, no)

    def number(self, tok, fld):
        text, line = tok
        if _NONFINITE.match(text):
            raise self.err(f"{text!r} is not a finite number", line, fld, "give a finite value")
        if not _NUMBER.match(text):
            raise self.err(f"{text!r} is not a number", line, fld,
                           "write a number such as 44733. or .21 or 1.5E3")
        return float(text.replace("d", "e").replace("D", "e"))

    def section(self, key, required=True):
        sec = self.sections.get(key)
        if sec is None and required:
            raise self.err(f"missing section {_REQUIRED[key]!r}", None, key,
                           f"add a line '{_REQUIRED[key]}' followed by its numbers")
        return sec

    def rows(self, sec, nrows, width, names):
        """Numbers of a section as ``nrows`` rows of ``width``; ``names(i, j)`` names a field."""
        toks = sec.tokens
        want = nrows * width
        if len(toks) < want:
            last = toks[-1][1] if toks else sec.line
            raise self.err(f"expected {nrows} row(s) of {width} numbers ({want}), found {len(toks)}",
                           last, names(len(toks) // width, len(toks) % width),
                           "complete the missing values or fix the count")
        if len(toks) > want:
            raise self.err(f"more numbers than expected ({len(toks)} for {nrows} row(s) of {width})",
                           toks[want][1], sec.key, "remove the extra values or fix the count")
        out = np.empty((nrows, width))
        for idx, tok in enumerate(toks):
            out[idx // width, idx % width] = self.number(tok, names(idx // width, idx % width))
        return out, [[toks[i * width + j][1] for j in range(width)] for i in range(nrows)]

    def count(self, sec, what):
        text, line = sec.tokens[0]
        if not re.match(r"^\d+\.?$", text):
            raise self.err(f"{text!r} is not a whole number", line, f"number of {what}",
                           "give the count as an integer")
        return int(float(text)), line


def parse_legacy(text: str, *, path: str = "<input>") -> EngineSystem:
    """Parse the text of an ENGSIM input file into an :class:`EngineSystem`.

    Raises
    ------
    InputError
        With file, line and field, for every malformed or non-physical input.
    """
    r = _Reader(text, path)

    wsec = r.section("weight")
    wval, wlines = r.rows(wsec, 1, 1, lambda i, j: "weight")
    weight = float(wval[0, 0])
    if weight <= 0:
        raise r.err(f"weight must be positive, got {weight:g}", wlines[0][0], "weight",
                    "give the engine weight in newtons")
    cg, _ = r.rows(r.section("cg"), 1, 3, lambda i, j: f"C.G. {_XYZ[j]} coordinate")

    msec = r.section("mount_coords")
    toks = msec.tokens
    if not toks:
        raise r.err("no mount coordinates", msec.line, "mount coordinates",
                    "give one row X Y Z per mount")
    n = None
    if len(toks) % 3 == 1:
        n, nline = r.count(_Section(msec.key, msec.line, toks[:1]), "mounts")
        msec = _Section(msec.key, msec.line, toks[1:])
        if len(msec.tokens) != 3 * n:
            raise r.err(f"the count line says {n} mounts but {len(msec.tokens) / 3:g} rows of X Y Z follow",
                        nline, "number of mounts", "fix the count or the rows")
    elif len(toks) % 3:
        raise r.err(f"{len(toks)} numbers is not a whole number of X Y Z rows", toks[-1][1],
                    "mount coordinates", "give three coordinates per mount")
    n = len(msec.tokens) // 3
    pos, _ = r.rows(msec, n, 3, lambda i, j: f"mount {i + 1} {_XYZ[j]} coordinate")

    stiff, slines = r.rows(r.section("mount_stiffness"), n, 6,
                           lambda i, j: f"mount {i + 1} {(_PQR[j] + ' rate') if j < 3 else _ANG[j - 3] + ' angle'}")

    def damping(key, what):
        sec = r.section(key, required=False)
        if sec is None:
            return np.zeros((n, 3)), None
        return r.rows(sec, n, 3, lambda i, j: f"mount {i + 1} {_PQR[j]} {what} damping")

    visc, vlines = damping("viscous", "viscous")
    struc, dlines = damping("structural", "structural")

    isec = r.section("inertia")
    inertia_in, _ = r.rows(isec, 3, 3, lambda i, j: f"inertia row {i + 1} column {j + 1}")
    principal = None
    psec = r.section("principal", required=False)
    if psec is not None:
        principal, _ = r.rows(psec, 3, 3, lambda i, j: f"principal axis {i + 1} angle to {_XYZ[j]}")

    cradle = []
    csec = r.section("cradle_count", required=False)
    if csec is not None and csec.tokens:
        nc, cline = r.count(csec, "cradle mounts")
        if len(csec.tokens) > 1:
            raise r.err("the cradle count line holds more than one number", cline, "number of cradle mounts")
        if nc:
            ccoords = r.section("cradle_coords", required=False)
            cstiff = r.section("cradle_stiffness", required=False)
            if ccoords is None or cstiff is None:
                raise r.err(f"{nc} cradle mounts announced but their coordinates or stiffness section is missing",
                            cline, "cradle", "add the 'Cradle mount coordinates' and 'Cradle stiffness' sections or give 0")
            cpos, _ = r.rows(ccoords, nc, 3, lambda i, j: f"cradle mount {i + 1} {_XYZ[j]} coordinate")
            ck, ckl = r.rows(cstiff, nc, 6, lambda i, j: f"cradle mount {i + 1} stiffness value {j + 1}")
            for i in range(nc):
                cradle.append(_model(r, lambda i=i: CradleMount(position=cpos[i], stiffness=ck[i]),
                                     ckl[i][0], f"cradle mount {i + 1}"))

    mounts = []
    for i in range(n):
        for j in range(3):
            for arr, lines, what in ((stiff, slines, "rate"), (visc, vlines, "viscous damping"),
                                     (struc, dlines, "structural damping")):
                if arr[i, j] < 0:
                    raise r.err(f"negative {what} {arr[i, j]:g}", lines[i][j], f"mount {i + 1} {_PQR[j]} {what}",
                                f"{what} must be >= 0")
        mounts.append(Mount(position=pos[i], rates=stiff[i, :3], angles_deg=stiff[i, 3:],
                            viscous=visc[i], structural=struc[i], name=f"mount{i + 1}"))

    tensor = -inertia_in.copy()
    np.fill_diagonal(tensor, np.diag(inertia_in))
    body = _model(r, lambda: RigidBody(mass=weight / STANDARD_GRAVITY_ENGSIM, inertia=tensor, cg=cg[0],
                                       principal_angles_deg=principal),
                  isec.line, "inertia matrix")
    system = EngineSystem(body=body, mounts=tuple(mounts), gravity=STANDARD_GRAVITY_ENGSIM,
                          title=Path(path).name, cradle=tuple(cradle))
    check_system(system, path=path, line=r.sections["mount_coords"].line, field="mounts")
    if principal is not None:
        check_principal_axes(system.body, path=path, line=psec.line)
    return system


def _model(r, build, line, fld):
    try:
        return build()
    except ModelError as exc:
        raise r.err(exc.message, line, fld, exc.hint) from None


def read_legacy(path) -> EngineSystem:
    """Read an ENGSIM input file. See :func:`parse_legacy`."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8", errors="replace")
    except OSError as exc:
        raise InputError(f"cannot read file ({exc.strerror})", path=str(path),
                         hint="check the file name") from None
    return parse_legacy(text, path=str(path))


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
    """
    _check_one_body(system)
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
    write_text_atomic(path, format_legacy(system))
