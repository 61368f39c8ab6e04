"""Fuzz: hostile inputs derived from the bundled examples (issue 14).

A seeded generator (numpy's ``default_rng``) mutates the bundled inputs
(``v6-diesel/INPUT.2``, ``v6-diesel-cradle.toml``, and ``engsim.io.format_*``
of both in SI and mm, and two variants whose last line ends in a number of
several digits, where only the final-line-break rule tells a cut inside it):
numbers replaced by NaN, infinity, 1e309, 400-digit
integers, text, booleans, strings, arrays, dates, or spelled differently;
lines deleted, duplicated, swapped, joined by odd separators, wrapped, indented;
tables reordered; files truncated at random bytes, spliced with random bytes;
odd whitespace, byte-order marks, deep nesting, wrong types of tables and keys.

Each case is classified by an oracle that is part of this test, not of engsim:
for TOML, tomllib (the TOML grammar) plus the documented schema (docs/input.md,
"Input files and conventions"); for the legacy format, the documented layout (``engsim.io.legacy``
docstring, "What is accepted, strictly") as sections of numbers.  The classes:

- ``same``: the mutation keeps the file valid and equal in meaning (whitespace,
  comments, ``1.0E5`` for ``100000.``, ``D`` exponents, a ``**`` count, keys and
  tables reordered, ...): the reader must give the same model, ``solve`` the
  same result;
- ``invalid``: the file breaks the format (syntax, a value that is not a
  finite number, a missing section or row, a count that does not match, a cut
  file, ...): the reader must refuse it with one located line;
- ``other``: a valid layout with other values (two rows swapped, a number
  changed, an optional key deleted): either outcome, but never a traceback and
  never NaN or Infinity in the output.

Every refusal must be an :class:`~engsim.errors.InputError` of one line naming
the file, the line (where there is one, and exactly the mutated line where the
mutation put a bad value), the field and a fix.  Every case runs in-process
(reader, ``engsim.solve``, the JSON report); every tenth also through
``engsim.cli.main(["solve", FILE, "--json"])``.  ``benchmarks/bench_fuzz.py``
runs the same generator on 20,000 cases and prints the counts.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import os
import re
import sys
import time
import tomllib
from dataclasses import dataclass, field
from decimal import Decimal
from pathlib import Path

import numpy as np
import pytest

import engsim
from engsim.cli import main
from engsim.errors import EngsimError, InputError
from engsim import read_input  # the checked reader every command uses
from engsim.io import format_legacy, format_toml, limits

#: Cases in the suite: about 30 s on the 2-core CI machine (bench_fuzz.py runs 20,000).
N_SUITE = 2000
SEED = 14
#: Every CLI_EVERY-th case also runs through engsim.cli.main (a call costs ~50 ms, mostly argparse).
CLI_EVERY = 10
#: A case slower than this counts as a hang (the slowest valid case, the cradle example, takes ~30 ms).
HANG_S = 10.0

BOM = b"\xef\xbb\xbf"
#: Characters that other systems take for line breaks; engsim splits lines on \n only.
ODD_SEPARATORS = ("\x0b", "\x0c", "\x1c", "\x1d", "\x1e", "\x85", "\u2028", "\u2029", "\r")
#: Python's whitespace (str.split) that is not a line break for engsim: whitespace in a legacy row.
ODD_WHITESPACE = ("\t", "\x0b", "\x0c", "\x1c", "\x1f", "\x85", "\xa0", "\u2028", "\u2029", "\u3000", "\r")
BIG_INT = "1" + "0" * 399  # 400 digits


# ---- the bases --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Base:
    name: str  # file name the cases are written under (the legacy title is the file name)
    kind: str  # "legacy" or "toml"
    data: bytes


def bases() -> list[Base]:
    legacy = engsim.example_path("v6-diesel").read_bytes()
    cradle_toml = engsim.example_path("v6-diesel-cradle").read_bytes()
    v6 = engsim.read_input(engsim.example_path("v6-diesel"))
    cradle = engsim.read_input(engsim.example_path("v6-diesel-cradle"))
    # two files whose last line ends in a number of several digits: a cut inside it keeps the layout
    # intact and is caught only by the rule that a file ends with a line break
    lines = legacy.decode().split("\n")
    lines[-2] = lines[-2][:-1] + "12.75"  # the last cradle row's last value (kept, never used)
    tail_toml = format_toml(v6).split("\n")
    engine = tail_toml.index("[engine]")
    block = tail_toml[engine:engine + 5]
    block = [block[0]] + block[2:] + [block[1]]  # mass last
    tail_toml = tail_toml[:engine] + tail_toml[engine + 5:-1] + [""] + block + [""]
    return [
        Base("INPUT.2", "legacy", legacy),
        Base("LAST-DIGITS.2", "legacy", "\n".join(lines).encode()),
        Base("engine-last.toml", "toml", "\n".join(tail_toml).encode()),
        Base("WRITTEN.2", "legacy", format_legacy(v6).encode()),
        Base("cradle.toml", "toml", cradle_toml),
        Base("si.toml", "toml", format_toml(v6).encode()),
        Base("mm.toml", "toml", format_toml(v6, units="mm").encode()),
        Base("cradle-si.toml", "toml", format_toml(cradle).encode()),
        Base("cradle-mm.toml", "toml", format_toml(cradle, units="mm").encode()),
    ]


# ---- the legacy oracle: the documented layout as sections of numbers ---------------------------------------

_L_HEADERS = (("cradle_count", "number of cradle"), ("cradle_coords", "cradle mount coordinates"),
              ("cradle_stiffness", "cradle stiffness"), ("weight", "engine weight"), ("cg", "c.g. coordinates"),
              ("mount_coords", "mount coordinates"), ("mount_stiffness", "mount stiffness"),
              ("inertia", "moment of inertia"), ("principal", "direction cosine"), ("viscous", "viscous damping"),
              ("structural", "structural damping"))
_L_ORDER = ("weight", "cg", "mount_coords", "mount_stiffness", "inertia", "principal", "viscous", "structural",
            "cradle_count", "cradle_coords", "cradle_stiffness")
_L_REQUIRED = set(_L_ORDER) - {"principal", "cradle_coords", "cradle_stiffness"}
_FORTRAN = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eEdD][+-]?\d+)?")
_WORD = re.compile(r"[+-]?(?:nan|inf|infinity)", re.IGNORECASE)
_WHOLE = re.compile(r"\d+\.?")
_OVERFLOW = Decimal("1.8e308")


def _legacy_lines(text):
    """(line number, kind, tokens) of the significant lines; kind: header key, "data", or None (not allowed)."""
    out = []
    for no, line in enumerate(text.split("\n"), start=1):
        s = line.strip()
        if not s or s[0] == "*":
            continue
        toks = s.split()
        if s[0] in "+-.0123456789" or _WORD.fullmatch(toks[0]):
            out.append((no, "data", toks))
        elif s[0] == "(":
            if any(_FORTRAN.fullmatch(t.strip("(),")) for t in toks):
                out.append((no, None, toks))
        else:
            low = " ".join(toks).lower()  # header words are separated by any whitespace
            out.append((no, next((k for k, w in _L_HEADERS if w in low), None), toks))
    return out


def legacy_meaning(data: bytes):
    """The meaning of a legacy file (a tuple of Decimal rows), or None when it breaks the layout."""
    if data.startswith(BOM):
        data = data[len(BOM):]
    text = data.decode("utf-8", errors="replace")
    if not text.strip() or not text.endswith("\n"):
        return None
    secs, order, cur = {}, [], None
    for _, kind, toks in _legacy_lines(text):
        if kind is None:
            return None
        if kind == "data":
            if cur is None:
                return None
            secs[cur].append(toks)
        else:
            if kind in secs:
                return None
            secs[kind], cur = [], kind
            order.append(kind)
    idx = [_L_ORDER.index(k) for k in order]
    if idx != sorted(idx) or not _L_REQUIRED <= set(order):
        return None

    def numbers(rows, want=None):
        out = []
        for t in (t for r in rows for t in r):
            if not _FORTRAN.fullmatch(t):
                return None
            d = Decimal(t.replace("d", "e").replace("D", "e"))
            if abs(d) >= _OVERFLOW:
                return None
            out.append(d)
        return out if want is None or len(out) == want else None

    rows = secs["mount_coords"]
    count = None
    if rows and len(rows[0]) == 1 and (_WHOLE.fullmatch(rows[0][0]) or sum(map(len, rows)) % 3 == 1):
        if not _WHOLE.fullmatch(rows[0][0]):
            return None
        count, rows = int(rows[0][0].rstrip(".")), rows[1:]
    coords = numbers(rows)
    if not coords or len(coords) % 3 or (count is not None and count != len(coords) // 3):
        return None
    n = len(coords) // 3
    meaning = [tuple(coords)]
    for key, want in (("weight", 1), ("cg", 3), ("mount_stiffness", 6 * n), ("inertia", 9), ("viscous", 3 * n),
                      ("structural", 3 * n)):
        vals = numbers(secs[key], want)
        if vals is None:
            return None
        meaning.append(tuple(vals))
    principal = numbers(secs["principal"], 9) if "principal" in secs else ()
    if principal is None:
        return None
    meaning.append(tuple(principal))
    ctoks = [t for r in secs["cradle_count"] for t in r]
    ccoords, cstiff = secs.get("cradle_coords"), secs.get("cradle_stiffness")
    if len(ctoks) > 1:
        return None
    if ctoks:
        if not _WHOLE.fullmatch(ctoks[0]):
            return None
        nc = int(ctoks[0].rstrip("."))
    else:
        cc = numbers(ccoords) if ccoords else None
        if not cc or len(cc) % 3:
            return None
        nc = len(cc) // 3
    if nc == 0:
        if any(numbers(s) != [] for s in (ccoords, cstiff) if s is not None):
            return None
        meaning += [(), ()]
    else:
        if ccoords is None or cstiff is None:
            return None
        cc, ck = numbers(ccoords, 3 * nc), numbers(cstiff, 6 * nc)
        if cc is None or ck is None:
            return None
        meaning += [tuple(cc), tuple(ck)]
    return tuple(meaning)


# ---- the TOML oracle: tomllib and the documented schema -------------------------------------------------

_T_TOP = {"title", "units", "gravity", "engine", "bodies", "mounts", "cradle"}
_T_BODY = {"name": None, "mass": ("", ()), "weight": ("", ()), "cg": ("length", (3,)),
           "inertia": ("inertia", (3, 3)), "products_of_inertia": ("inertia", (3, 3)),
           "principal_axes_angles_deg": ("", (3, 3))}
_T_MOUNT = {"name": None, "between": None, "position": ("length", (3,)), "rates": ("stiffness", (3,)),
            "angles_deg": ("", (3,)), "viscous": ("viscous", (3,)), "structural": ("stiffness", (3,))}
_T_CRADLE = {"position": ("length", (3,)), "stiffness": ("stiffness", (6,))}
_T_EXP = {"SI": {"": 0, "length": 0, "stiffness": 0, "viscous": 0, "inertia": 0},
          "mm": {"": 0, "length": -3, "stiffness": 3, "viscous": 3, "inertia": -6}}


def _numeric(value, shape, exp, shift_cols=None) -> bool:
    """A TOML value of ``shape`` whose leaves are real numbers, finite in double precision after the unit shift."""
    if shape:
        return (isinstance(value, list) and len(value) == shape[0]
                and all(_numeric(v, shape[1:], 0 if shift_cols and i >= shift_cols else exp)
                        for i, v in enumerate(value)))
    if isinstance(value, bool) or not isinstance(value, (int, Decimal)):
        return False
    d = Decimal(value)
    return d.is_finite() and abs(d.scaleb(exp)) < _OVERFLOW


def _table_ok(t, schema, exps, required) -> bool:
    if not isinstance(t, dict) or set(t) - set(schema) or not required(t):
        return False
    for k, v in t.items():
        spec = schema[k]
        if k == "name":
            if not (isinstance(v, str) and v):
                return False
        elif k == "between":
            if not (isinstance(v, list) and len(v) == 2 and all(isinstance(s, str) and s for s in v)):
                return False
        elif not _numeric(v, spec[1], exps[spec[0]], 3 if k == "stiffness" else None):
            return False
    return True


def toml_meaning(data: bytes):
    """The TOML document (numbers as Decimal, equal by value), or None when it breaks TOML or the schema."""
    if data.startswith(BOM):
        data = data[len(BOM):]
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        return None
    if not text.strip() or not text.endswith("\n"):
        return None
    try:
        doc = tomllib.loads(text, parse_float=Decimal)
    except (tomllib.TOMLDecodeError, RecursionError, ValueError):
        return None
    if set(doc) - _T_TOP:
        return None
    units = doc.get("units", "SI")
    if not isinstance(units, str) or units not in _T_EXP:
        return None
    exps = _T_EXP[units]
    if "title" in doc and not isinstance(doc["title"], str):
        return None
    if "gravity" in doc and not _numeric(doc["gravity"], (), 0):
        return None

    def body_required(t):
        return ("mass" in t) != ("weight" in t) and ("inertia" in t) != ("products_of_inertia" in t) and "cg" in t

    if not _table_ok(doc.get("engine"), _T_BODY, exps, body_required):
        return None
    for key, schema, required, nonempty in (
            ("bodies", _T_BODY, lambda t: body_required(t) and "name" in t, False),
            ("mounts", _T_MOUNT, lambda t: "position" in t and "rates" in t, True),
            ("cradle", _T_CRADLE, lambda t: "position" in t and "stiffness" in t, False)):
        tables = doc.get(key, [])
        if not isinstance(tables, list) or (nonempty and not tables):
            return None
        if not all(_table_ok(t, schema, exps, required) for t in tables):
            return None
    return doc


def meaning(kind, data):
    return legacy_meaning(data) if kind == "legacy" else toml_meaning(data)


# ---- mutations ------------------------------------------------------------------------------------------

@dataclass
class Case:
    base: Base
    op: str
    data: bytes
    expect: str = ""  # "same", "invalid" or "other" (the oracle's verdict)
    line: tuple | None = None  # (first, last): the lines the error may name (a bad value put there)


def pick(rng, seq):
    """An element of ``seq`` (numpy's choice would turn strings into fixed-width arrays, losing "\\x00")."""
    seq = list(seq)
    return seq[int(rng.integers(len(seq)))]


def _respell_fortran(rng, t: str) -> str:
    """The same decimal value spelled another Fortran way (exponent, D, leading +, trailing zero)."""
    d = Decimal(t.replace("d", "e").replace("D", "e"))
    k = int(rng.integers(-3, 4))
    plain = format(d.scaleb(-k), "f")
    choice = int(rng.integers(0, 5))
    if choice == 0:
        return f"{plain}{pick(rng, 'EeDd')}{'+' if k >= 0 and rng.random() < 0.5 else ''}{k}"
    if choice == 1 and not t.startswith(("-", "+")):
        return "+" + t
    if choice == 2:
        return format(d, "f") + ("0" if "." in format(d, "f") else ".")
    if choice == 3:
        return f"{plain}E{k}"
    return f"{format(d.scaleb(-k), 'f')}D{k:+d}"


def _respell_toml(rng, t: str) -> str:
    """The same value spelled another TOML way (exponent form, leading +, underscores, trailing zeros)."""
    d = Decimal(t.replace("_", ""))
    is_int = not any(c in t for c in ".eE")
    choice = int(rng.integers(0, 4))
    if choice == 0 and not t.startswith(("+", "-")):
        return "+" + t
    if choice == 1:
        digits = re.match(r"([+-]?)(\d+)(.*)", t)
        sign, whole, rest = digits.groups()
        if len(whole) > 1 and not whole.startswith("0"):
            cut = int(rng.integers(1, len(whole)))
            return f"{sign}{whole[:cut]}_{whole[cut:]}{rest}"
        return t + ("" if not is_int else "")
    if choice == 2 and not is_int:
        m = re.match(r"([^eE]*\.\d+)(.*)", t)
        if m:
            return m.group(1) + "0" + m.group(2)
    if is_int and rng.random() < 0.5:
        return t + ".0"
    k = int(rng.integers(-3, 4))
    mant = format(d.scaleb(-k), "f")
    return f"{mant}{pick(rng, 'eE')}{'+' if k >= 0 and rng.random() < 0.5 else ''}{k}"


_BAD_NUMBERS = ("nan", "NaN", "inf", "-inf", "+Infinity", "1e309", "-1e309", BIG_INT, "-" + BIG_INT)
_BAD_LEGACY = _BAD_NUMBERS + ("1D999", "abc", "x1.5", "1.2.3", "1,5", "--1", "0x1F", "1e", "T", ".TRUE.", "\x00")
_BAD_TOML = _BAD_NUMBERS + ("true", "false", '"223667"', "'1.0'", "[1.0]", "{ }", "1979-05-27", "07:32:00",
                            "1_", "0x1F", "05")
_OTHER_NUMBERS = ("0", "-1", "1e300", "-1e300", "1e-300", "1e20", "1e-20", "2e19", "123456789012345678901234567890")


def _data_tokens(text):
    """(line index, token index, token, is_count) of every number token of a legacy text."""
    lines = text.split("\n")
    out = []
    prev_header = ""
    for i, line in enumerate(lines):
        s = line.strip()
        if not s or s[0] == "*":
            continue
        if s[0] in "+-.0123456789":
            toks = s.split()
            is_count = len(toks) == 1 and _WHOLE.fullmatch(toks[0]) and (
                "number of cradle" in prev_header or ("mount coordinates" in prev_header
                                                      and "cradle" not in prev_header))
            out += [(i, j, t, bool(is_count)) for j, t in enumerate(toks)]
            prev_header = ""
        else:
            prev_header = s.lower()
    return out


_TOML_NUMBER = re.compile(r"(?<![\w.+\-])[+-]?\d[\d_]*(?:\.\d[\d_]*)?(?:[eE][+-]?\d+)?(?![\w.:\-])")
_TOML_KEY_LINE = re.compile(r"^\s*[A-Za-z0-9_-]+\s*=")


def _code_part(line: str) -> str:
    """The line with string contents and the comment masked (same length; numbers there are not values)."""
    out, quote = [], None
    for c in line:
        if quote:
            out.append(c if c == quote else "x")
            if c == quote:
                quote = None
        elif c in "\"'":
            quote = c
            out.append(c)
        elif c == "#":
            break
        else:
            out.append(c)
    return "".join(out).ljust(len(line), " ")


def _statement_end(lines, key_line):
    """Index of the line that closes the brackets opened on ``key_line`` (a multi-line array)."""
    depth = 0
    for i in range(key_line, len(lines)):
        code = _code_part(lines[i])
        depth += code.count("[") + code.count("{") - code.count("]") - code.count("}")
        if depth <= 0:
            return i
    return len(lines) - 1


def _toml_numbers(text):
    """(line index, start, end, (key line index, statement's last line index)) of every number literal in a
    value position (a bad value there is reported on the key's line, or, when it breaks the TOML syntax of a
    multi-line array, where the parser stops inside that statement)."""
    lines = text.split("\n")
    out, key_line = [], None
    for i, line in enumerate(lines):
        code = _code_part(line)
        if _TOML_KEY_LINE.match(code):
            key_line = (i, _statement_end(lines, i))
            start = code.index("=") + 1
        elif code.lstrip().startswith("["):
            if re.match(r"^\s*\[\[?\s*[A-Za-z]", code):
                key_line = None
                continue
            start = 0
        else:
            continue
        if key_line is None:
            continue
        out += [(i, m.start(), m.end(), key_line) for m in _TOML_NUMBER.finditer(code, start)]
    return out


def _lines(text):
    return text.split("\n")


def _join(lines):
    return "\n".join(lines)


def _random_line(rng, lines, *, nonempty=True):
    idx = [i for i, ln in enumerate(lines[:-1]) if ln.strip() or not nonempty] or [0]
    return int(rng.choice(idx))


def mutate(rng, base: Base) -> Case:
    """One mutation of ``base``; the expected class is set by :func:`classify`."""
    text = base.data.decode("utf-8")
    lines = _lines(text)  # the last entry is "" (the file ends with a line break)
    legacy = base.kind == "legacy"
    op = pick(rng, OPS_LEGACY if legacy else OPS_TOML)
    line = None
    if op in ("bad-number", "same-number", "other-number"):
        if legacy:
            i, j, tok, is_count = _data_tokens(text)[int(rng.integers(len(_data_tokens(text))))]
            toks = lines[i].split()
            if op == "bad-number":
                toks[j] = pick(rng, _BAD_LEGACY)
                line = (i + 1, i + 1)
            elif op == "same-number":
                toks[j] = (tok + "." if not tok.endswith(".") else tok[:-1]) if is_count else _respell_fortran(rng, tok)
            else:
                toks[j] = pick(rng, _OTHER_NUMBERS)
            lines[i] = (" " if rng.random() < 0.5 else "") + " ".join(toks)
        else:
            nums = _toml_numbers(text)
            i, a, b, key_line = nums[int(rng.integers(len(nums)))]
            tok = lines[i][a:b]
            if op == "bad-number":
                new = pick(rng, _BAD_TOML)
                line = (key_line[0] + 1, key_line[1] + 1)
            elif op == "same-number":
                new = _respell_toml(rng, tok)
            else:
                new = pick(rng, _OTHER_NUMBERS)
            lines[i] = lines[i][:a] + new + lines[i][b:]
        data = _join(lines).encode()
    elif op == "delete-token" and legacy:
        i, j, tok, _ = _data_tokens(text)[int(rng.integers(len(_data_tokens(text))))]
        toks = lines[i].split()
        del toks[j]
        lines[i] = " ".join(toks)
        data = _join(lines).encode()
    elif op == "delete-line":
        del lines[_random_line(rng, lines)]
        data = _join(lines).encode()
    elif op == "duplicate-line":
        i = _random_line(rng, lines)
        lines.insert(i, lines[i])
        data = _join(lines).encode()
    elif op == "swap-lines":
        i = _random_line(rng, lines)
        j = min(len(lines) - 2, i + 1) if rng.random() < 0.5 else _random_line(rng, lines)
        lines[i], lines[j] = lines[j], lines[i]
        data = _join(lines).encode()
    elif op == "insert-comment":
        i = int(rng.integers(0, len(lines)))
        lines.insert(i, pick(rng, ["*** a comment", "**", "*", ""] if legacy else
                                       ["# a comment", "", "   # indented comment", "#"]))
        data = _join(lines).encode()
    elif op == "whitespace":
        i = _random_line(rng, lines)
        ws = [" ", "  ", "\t"] + (list(ODD_WHITESPACE) if legacy else [])
        parts = lines[i].split(" ")
        k = int(rng.integers(0, len(parts) + 1))
        lines[i] = " ".join(parts[:k]) + pick(rng, ws) + (" " if k else "") + " ".join(parts[k:])
        data = _join(lines).encode()
    elif op == "odd-separator":
        sep = pick(rng, ODD_SEPARATORS)
        i = _random_line(rng, lines)
        if rng.random() < 0.5:  # in place of a line break: two lines become one
            lines[i] = lines[i] + sep + lines.pop(i + 1) if i + 1 < len(lines) - 1 else lines[i] + sep
        else:  # inside a line, or in a comment
            lines[i] = lines[i] + (" # x" if not legacy and rng.random() < 0.5 and "#" not in lines[i] else "") + sep
        data = _join(lines).encode()
    elif op == "crlf":
        data = text.replace("\n", "\r\n").encode()
    elif op == "bom":
        data = BOM + base.data
    elif op == "case" and legacy:
        heads = [i for i, ln in enumerate(lines) if ln.strip() and ln.strip()[0].isalpha()]
        i = int(rng.choice(heads))
        lines[i] = lines[i].upper() if rng.random() < 0.5 else lines[i].lower()
        data = _join(lines).encode()
    elif op == "wrap" and legacy:
        rows = [i for i, ln in enumerate(lines) if ln.strip()[:1] in tuple("+-.0123456789") and len(ln.split()) > 1]
        i = int(rng.choice(rows))
        toks = lines[i].split()
        k = int(rng.integers(1, len(toks)))
        lines[i:i + 1] = [" ".join(toks[:k]), "   " + " ".join(toks[k:])]
        data = _join(lines).encode()
    elif op == "swap-headers" and legacy:  # two sections change places (or names)
        heads = [i for i, ln in enumerate(lines) if ln.strip() and ln.strip()[0].isalpha()]
        i, j = (int(x) for x in rng.choice(heads, 2, replace=False))
        if rng.random() < 0.5:  # sections of the same size: the layout stays whole, only the order tells
            low = [" ".join(ln.split()).lower() for ln in lines]
            pair = pick(rng, [("viscous damping", "structural damping"), ("moment of inertia", "direction cosine")])
            found = [next((k for k, ln in enumerate(low) if w in ln), None) for w in pair]
            if None not in found:
                i, j = found
        lines[i], lines[j] = lines[j], lines[i]
        data = _join(lines).encode()
    elif op == "count-stars" and legacy:
        counts = [(i, t) for i, _, t, c in _data_tokens(text) if c]
        i, _ = counts[int(rng.integers(len(counts)))]
        lines[i] = pick(rng, ["**", "", "***"])
        data = _join(lines).encode()
    elif op == "truncate":
        data = base.data[:int(rng.integers(0, len(base.data)))]
    elif op == "random-bytes":
        a = int(rng.integers(0, len(base.data)))
        junk = rng.integers(0, 256, int(rng.integers(1, 40)), dtype=np.uint8).tobytes()
        data = base.data[:a] + junk + base.data[a + int(rng.integers(0, 20)):]
    elif op == "random-file":
        data = rng.integers(0, 256, int(rng.integers(1, 4000)), dtype=np.uint8).tobytes()
        if rng.random() < 0.5:
            data += b"\n"
    elif op == "move-table" and not legacy:
        data = _move_table(rng, lines).encode()
    elif op == "swap-keys" and not legacy:
        data = _swap_keys(rng, lines).encode()
    elif op == "bad-type" and not legacy:
        data = _bad_type(rng, text).encode()
    elif op == "deep-nesting":
        depth = int(rng.choice([limits.MAX_NESTING + 1, 100, 1000, 100_000]))
        if legacy:
            lines.insert(_random_line(rng, lines), "[" * depth)
            data = _join(lines).encode()
        else:
            data = (text.replace("[engine]", f"nested = {'[' * depth}{']' * depth}\n\n[engine]", 1)
                    if rng.random() < 0.5 else "x = " + "[" * depth + "\n").encode()
    else:  # an op of the other format's list: fall back to deleting a line
        op = "delete-line"
        del lines[_random_line(rng, lines)]
        data = _join(lines).encode()
    return Case(base, op, data, line=line)


OPS_LEGACY = ("bad-number", "bad-number", "bad-number", "same-number", "same-number", "other-number",
              "delete-token", "delete-line", "delete-line", "duplicate-line", "swap-lines", "swap-lines",
              "insert-comment", "whitespace", "whitespace", "odd-separator", "odd-separator", "crlf", "bom", "case",
              "wrap", "count-stars", "swap-headers", "truncate", "truncate", "random-bytes", "random-file",
              "deep-nesting")
OPS_TOML = ("bad-number", "bad-number", "bad-number", "same-number", "same-number", "other-number",
            "delete-line", "delete-line", "duplicate-line", "swap-lines", "swap-lines", "insert-comment",
            "whitespace", "odd-separator", "odd-separator", "crlf", "bom", "truncate", "truncate", "random-bytes",
            "random-file", "move-table", "swap-keys", "bad-type", "bad-type", "deep-nesting")


def _blocks(lines):
    """[(start, stop)] of the table blocks ([x] / [[x]] to the next header or the end)."""
    heads = [i for i, ln in enumerate(lines) if re.match(r"^\[\[?[A-Za-z]", ln)]
    return [(a, b) for a, b in zip(heads, heads[1:] + [len(lines) - 1])]


def _move_table(rng, lines) -> str:
    """A table block moved to the end (same meaning unless it changes the order of an array of tables)."""
    blocks = _blocks(lines)
    a, b = blocks[int(rng.integers(len(blocks)))]
    block = lines[a:b]
    rest = lines[:a] + lines[b:-1]
    return _join(rest + [""] + block + [""])


def _swap_keys(rng, lines) -> str:
    """Two one-line keys of one table block swapped (same meaning)."""
    blocks = _blocks(lines)
    a, b = blocks[int(rng.integers(len(blocks)))]
    keys = [i for i in range(a + 1, b) if _TOML_KEY_LINE.match(lines[i])
            and _code_part(lines[i]).count("[") == _code_part(lines[i]).count("]")]
    if len(keys) >= 2:
        i, j = rng.choice(keys, 2, replace=False)
        lines[i], lines[j] = lines[j], lines[i]
    return _join(lines)


_BAD_TYPES = ('units = ["mm"]', 'units = {length = "mm"}', 'units = 5', 'title = 5', 'title = ["a"]', "cradle = 5",
              "mounts = [1]", "mounts = []", "bodies = 3", "bodies = [1, 2]", "engine = 5", "gravity = true",
              'gravity = "9.8"', "gravity = [9.8]", "gravity = nan", "gravity = 1e309", "unknown = 1")
_BAD_MOUNT_KEYS = ("between = [1, 2]", 'between = ["ground"]', "between = 5", "name = 5", 'name = ""',
                   "rates = [1.0, true, 2.0]", 'position = ["0", 0.0, 0.0]', "viscous = {}", "rates = [[1.0]]",
                   "position = [1.0, 2.0]", "ratez = [1.0, 2.0, 3.0]")


def _bad_type(rng, text) -> str:
    """A key of the wrong type (top level, or in the first mount)."""
    if rng.random() < 0.5:
        new = pick(rng, _BAD_TYPES)
        key = new.split(" =")[0]
        lines = [ln for ln in text.split("\n") if not re.match(rf"^{key}\s*=", ln)]
        first = next(i for i, ln in enumerate(lines) if ln.startswith("["))
        lines.insert(first, new)
        if key in ("mounts", "engine", "cradle", "bodies"):  # the tables of that name would clash
            lines = _drop_tables(lines, key)
        return _join(lines)
    new = pick(rng, _BAD_MOUNT_KEYS)
    key = new.split(" =")[0]
    lines = text.split("\n")
    i = next(k for k, ln in enumerate(lines) if ln.startswith("[[mounts]]")) + 1
    j = i
    while j < len(lines) and not lines[j].startswith("["):
        if re.match(rf"^{key}\s*=", lines[j]):
            del lines[j]
            continue
        j += 1
    lines.insert(i, new)
    return _join(lines)


def _drop_tables(lines, key):
    out, skip = [], False
    for ln in lines:
        if re.match(r"^\[\[?", ln):
            skip = re.match(rf"^\[\[?{key}\]\]?", ln) is not None
        if not skip:
            out.append(ln)
    return out


def classify(case: Case, base_meaning) -> Case:
    m = meaning(case.base.kind, case.data)
    case.expect = "invalid" if m is None else "same" if m == base_meaning else "other"
    if case.expect != "invalid":
        case.line = None
    return case


def generate(n: int, seed: int = SEED):
    """``n`` classified cases, deterministic for a seed."""
    rng = np.random.default_rng(seed)
    all_bases = bases()
    meanings = {b.name: meaning(b.kind, b.data) for b in all_bases}
    for b in all_bases:
        assert meanings[b.name] is not None, b.name  # the oracle accepts every base
    for _ in range(n):
        base = all_bases[int(rng.integers(len(all_bases)))]
        yield classify(mutate(rng, base), meanings[base.name])


# ---- running the cases ----------------------------------------------------------------------------------

@dataclass
class Report:
    n: int = 0
    counts: dict = field(default_factory=dict)  # expect class -> cases
    outcomes: dict = field(default_factory=dict)  # "exit 0" / "exit 2" -> cases
    failures: dict = field(default_factory=dict)  # failure kind -> [description]
    slowest_s: float = 0.0

    def fail(self, kind, case, detail):
        self.failures.setdefault(kind, []).append(f"{case.base.name} {case.op} ({case.expect}): {detail}")

    def summary(self) -> str:
        lines = [f"{self.n} cases, expected {self.counts}, outcomes {self.outcomes}, slowest {self.slowest_s:.2f} s"]
        for kind, items in self.failures.items():
            lines.append(f"{kind}: {len(items)}")
            lines += [f"    {d}" for d in items[:5]]
        return "\n".join(lines)


FAILURE_KINDS = ("traceback", "hang", "invalid accepted", "NaN in output", "unlocated message", "wrong line",
                 "same input, other result", "cli disagrees")


def _no_nonfinite(text):
    def bad(c):
        raise ValueError(f"{c} in the output")
    json.loads(text, parse_constant=bad)


def _solve_json(system) -> str:
    from engsim.report.text import to_dict
    return json.dumps(to_dict(engsim.solve(system)), allow_nan=False)


class Runner:
    """Runs cases in a folder: each is written to its base's file name there."""

    def __init__(self, folder: Path):
        self.folder = Path(folder)
        self.reference = {}
        for b in bases():
            path = self.folder / b.name
            path.write_bytes(b.data)
            self.reference[b.name] = (read_input(path), _solve_json(read_input(path)))

    def run(self, case: Case, report: Report, *, cli: bool = False):
        report.n += 1
        report.counts[case.expect] = report.counts.get(case.expect, 0) + 1
        path = self.folder / case.base.name
        path.write_bytes(case.data)
        t0 = time.perf_counter()
        outcome, detail = self._direct(case, path, report)
        dt = time.perf_counter() - t0
        report.slowest_s = max(report.slowest_s, dt)
        if dt > HANG_S:
            report.fail("hang", case, f"{dt:.1f} s")
        if outcome is None:
            return
        report.outcomes[outcome] = report.outcomes.get(outcome, 0) + 1
        if cli:
            self._cli(case, path, outcome, report)

    def _direct(self, case, path, report):
        n_lines = case.data.count(b"\n") + 1
        try:
            with _quiet_warnings():
                system = read_input(path)
        except InputError as err:
            msg = str(err)
            if ("\n" in msg or not msg.startswith(str(path)) or not err.field or not err.hint
                    or (err.line is not None and not 1 <= err.line <= n_lines)):
                report.fail("unlocated message", case, msg)
            elif case.line is not None and not (err.line is not None and case.line[0] <= err.line <= case.line[1]):
                report.fail("wrong line", case, f"expected line {'-'.join(map(str, sorted(set(case.line))))}: {msg}")
            if case.expect == "same":
                report.fail("same input, other result", case, msg)
            return "exit 2", msg
        except Exception as exc:  # noqa: BLE001 - what the fuzz is looking for
            report.fail("traceback", case, f"{type(exc).__name__}: {str(exc)[:200]}")
            return None, None
        if case.expect == "invalid":
            report.fail("invalid accepted", case, "read without an error")
        try:
            with _quiet_warnings():
                out = _solve_json(system)
        except EngsimError as exc:  # refused after reading: no file or line
            report.fail("unlocated message", case, f"solve: {exc}")
            return "exit 2", str(exc)
        except ValueError as exc:
            if "JSON compliant" in str(exc):
                report.fail("NaN in output", case, str(exc))
            else:
                report.fail("traceback", case, f"ValueError: {exc}")
            return None, None
        except Exception as exc:  # noqa: BLE001
            report.fail("traceback", case, f"solve: {type(exc).__name__}: {str(exc)[:200]}")
            return None, None
        if case.expect == "same":
            ref_system, ref_out = self.reference[case.base.name]
            if system != ref_system or out != ref_out:
                report.fail("same input, other result", case, "the model or the report differs")
        return "exit 0", out

    def _cli(self, case, path, outcome, report):
        out, err = io.StringIO(), io.StringIO()
        try:
            with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
                code = main(["solve", str(path), "--json"])
        except Exception as exc:  # noqa: BLE001
            report.fail("traceback", case, f"cli: {type(exc).__name__}: {exc}")
            return
        errors = [ln for ln in err.getvalue().splitlines() if not ln.startswith("warning: ")]
        if code != {"exit 0": 0, "exit 2": 2}[outcome]:
            report.fail("cli disagrees", case, f"exit {code}, in-process {outcome}: {err.getvalue()[:200]}")
        elif code == 0:
            try:
                _no_nonfinite(out.getvalue())
            except ValueError as exc:
                report.fail("NaN in output", case, f"cli: {exc}")
        elif len(errors) != 1 or not errors[0].startswith(f"error: {path}") or out.getvalue():
            report.fail("unlocated message", case, f"cli: {err.getvalue()[:200]}")


@contextlib.contextmanager
def _quiet_warnings():
    import warnings
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        yield


def run_fuzz(n: int, folder, seed: int = SEED, *, cli_every: int = CLI_EVERY) -> Report:
    runner, report = Runner(folder), Report()
    for k, case in enumerate(generate(n, seed)):
        runner.run(case, report, cli=cli_every > 0 and k % cli_every == 0)
    return report


# ---- the tests ------------------------------------------------------------------------------------------

@pytest.mark.slow  # over ~10 s on the 2-core machine; runs in make test
def test_fuzz_hostile_inputs(tmp_path):
    report = run_fuzz(N_SUITE, tmp_path)
    assert report.n == N_SUITE
    assert not report.failures, report.summary()
    # the generator covers every class: a fuzz that generates no invalid or no same case tests nothing
    assert report.counts.get("invalid", 0) >= 0.4 * N_SUITE, report.summary()
    assert report.counts.get("same", 0) >= 0.15 * N_SUITE, report.summary()
    assert report.counts.get("other", 0) >= 0.02 * N_SUITE, report.summary()
    assert report.outcomes.get("exit 0", 0) >= 0.2 * N_SUITE, report.summary()


def test_the_oracles_accept_the_bases_and_know_meaning_preserving_edits():
    for b in bases():
        m = meaning(b.kind, b.data)
        assert m is not None, b.name
        assert meaning(b.kind, BOM + b.data) == m
        assert meaning(b.kind, b.data[:-1]) is None  # cut before its last line break
    legacy = bases()[0].data.decode()
    assert legacy_meaning(legacy.replace("223667.", "2.23667D5").encode()) == legacy_meaning(legacy.encode())
    assert legacy_meaning(legacy.replace("223667.", "223667.5").encode()) not in (None, legacy_meaning(legacy.encode()))
    assert legacy_meaning(legacy.replace("223667.", "1e309").encode()) is None
    assert legacy_meaning(legacy.replace("Mount viscous damping", "Mount viscous dampng").encode()) is None


def test_the_generator_is_deterministic():
    a = [(c.base.name, c.op, c.data, c.expect) for c in generate(50, seed=3)]
    b = [(c.base.name, c.op, c.data, c.expect) for c in generate(50, seed=3)]
    assert a == b and len({x[2] for x in a}) > 40


# ---- hand-made hostile files ----------------------------------------------------------------------------

def _read_error(path) -> InputError:
    with pytest.raises(InputError) as info:
        read_input(path)
    err = info.value
    assert "\n" not in str(err) and str(err).startswith(str(path)) and err.hint, str(err)
    return err


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="needs FIFOs")
def test_fifo_device_folder_refused_without_reading(tmp_path):
    fifo = tmp_path / "pipe.2"
    os.mkfifo(fifo)  # reading it would block forever
    t0 = time.perf_counter()
    assert "FIFO" in str(_read_error(fifo))
    assert time.perf_counter() - t0 < 1.0
    if os.path.exists("/dev/zero"):
        assert "character device" in str(_read_error(Path("/dev/zero")))
    assert "folder" in str(_read_error(tmp_path))
    assert "cannot read" in str(_read_error(tmp_path / "missing.toml"))


def test_file_over_the_size_limit_refused_before_reading(tmp_path):
    big = tmp_path / "big.toml"
    with open(big, "wb") as fh:  # sparse: no disk used, nothing to read
        fh.truncate(limits.MAX_INPUT_BYTES + 1)
    msg = str(_read_error(big))
    assert f"more than the limit of {limits.MAX_INPUT_BYTES} bytes" in msg and "MAX_INPUT_BYTES" in msg


def test_empty_and_unterminated_files(tmp_path):
    for name in ("e.toml", "E.2"):
        p = tmp_path / name
        p.write_text("")
        assert "empty" in str(_read_error(p))
    cut = tmp_path / "cut.2"
    text = engsim.example_path("v6-diesel").read_text()
    cut.write_text(text.replace("15.69", "15.6").rstrip("\n")[:-1])  # cut inside the last number
    err = _read_error(cut)
    assert err.line == text.count("\n") and "cut short" in str(err)


def test_byte_order_mark_accepted_and_non_utf8_located(tmp_path, v6):
    p = tmp_path / "bom.toml"
    p.write_bytes(BOM + format_toml(v6).encode())
    assert read_input(p) == v6  # the title is in the file
    bad = tmp_path / "latin.toml"
    bad.write_bytes(format_toml(v6).replace('title = "INPUT.2"', 'title = "caf\u00e9"').encode("latin-1"))
    err = _read_error(bad)
    assert err.line == 2 and "0xe9 at column 13 is not UTF-8" in str(err) and "UTF-8" in err.hint


def test_deep_nesting_refused_with_the_limit(tmp_path):
    p = tmp_path / "deep.toml"
    p.write_text("x = 1\ny = " + "[" * 100_000 + "\n")
    err = _read_error(p)
    assert err.line == 2 and f"more than {limits.MAX_NESTING} deep" in str(err) and "MAX_NESTING" in str(err)
    # brackets inside strings are not nesting: the quick count is over-cautious, the exact one is not fooled
    ok = tmp_path / "strings.toml"
    ok.write_text(format_toml(engsim.read_input(engsim.example_path("v6-diesel")))
                  .replace('title = "INPUT.2"', 'title = "' + "[" * 100 + '"'))
    assert read_input(ok).title == "[" * 100
    # closing brackets hidden in strings make a deep file look shallow: tomllib's recursion is caught
    hidden = tmp_path / "hidden.toml"
    hidden.write_text("x = " + '["]", ' * 5000 + "\n")
    assert "nest deeper than the parser can follow" in str(_read_error(hidden))


def test_integer_of_more_digits_than_python_converts(tmp_path, v6):
    p = tmp_path / "digits.toml"
    p.write_text(format_toml(v6).replace("mass = 276.7", "mass = " + "7" * 5000))
    err = _read_error(p)
    assert err.line == 7 and "4300 digits" in str(err)


@pytest.mark.parametrize("sep", ["\x0b", "\x0c", "\x85", "\u2028", "\u2029", "\x1c"])
def test_odd_separators_do_not_shift_line_numbers(sep, tmp_path, v6):
    # legacy: the separator is whitespace inside line 3; the error on line 16 is still line 16
    text = engsim.example_path("v6-diesel").read_text()
    lines = text.split("\n")
    lines[2] = lines[2] + sep + "  "
    lines[15] = lines[15].replace("170167.", "17x0167.")
    p = tmp_path / "sep.2"
    p.write_text("\n".join(lines))
    err = _read_error(p)
    assert err.line == 16 and err.field == "mount 2 compression rate", str(err)
    # TOML: the separator in a comment on line 1; the error on the rates line is that line
    toml = format_toml(v6).replace("rates = [170167.0", "rates = [true")
    toml = toml.replace("# engsim input file", "# engsim" + sep + " input file", 1)
    q = tmp_path / "sep.toml"
    q.write_text(toml)
    want = toml.split("\n").index(next(ln for ln in toml.split("\n") if ln.startswith("rates = [true"))) + 1
    if sep in ("\x0b", "\x0c", "\x1c"):  # control characters are not allowed in TOML comments: line 1
        assert _read_error(q).line == 1
    else:
        err = _read_error(q)
        assert err.line == want and err.field == "mounts[1].rates[0]" and "boolean" in str(err), str(err)


def test_wrong_types_are_located_input_errors(tmp_path, v6):
    base = format_toml(v6)
    cases = {'units = ["mm"]': "units", "units = {length = \"mm\"}": "units", "cradle = 5": "cradle",
             "mounts = [1]": "mounts", "title = 5": "title", "gravity = true": "gravity", "bodies = 3": "bodies"}
    for edit, fld in cases.items():
        key = edit.split(" =")[0]
        lines = [ln for ln in base.split("\n") if not ln.startswith(f"{key} =")]
        lines.insert(1, edit)
        if key in ("cradle", "mounts"):
            lines = _drop_tables(lines, key)
        p = tmp_path / "types.toml"
        p.write_text("\n".join(lines))
        err = _read_error(p)
        assert err.field == fld and err.line == 2, (edit, str(err))


def test_mount_count_limits(tmp_path):
    text = engsim.example_path("v6-diesel").read_text()
    p = tmp_path / "many.2"
    p.write_text(text.replace("etc.)\n4\n", "etc.)\n" + "9" * 40 + "\n"))
    err = _read_error(p)
    assert err.line == 8 and "MAX_MOUNTS" in str(err) and f"limit of {limits.MAX_MOUNTS}" in str(err)
    assert limits.MAX_MOUNTS >= 20_000 and limits.MAX_BODIES >= 10


def test_solve_ratio_range_and_finite_output_guard(monkeypatch, capsys):
    assert main(["solve", "--example", "v6-diesel", "--ratio", "1e-308"]) == 2
    err = capsys.readouterr().err
    assert "--ratio must be positive, between" in err and "1 to 3 for real mounts" in err
    import engsim.report.text as text_report
    real = text_report.to_dict

    def with_nan(sol, **kw):
        d = real(sol, **kw)
        d["frequencies_hz"][2] = math.nan
        return d
    monkeypatch.setattr(text_report, "to_dict", with_nan)
    assert main(["solve", "--example", "v6-diesel", "--json"]) == 2
    out, err = capsys.readouterr()
    assert out == "" and "frequencies_hz[2] is not a finite number" in err and err.count("\n") == 1


def _many_mounts_legacy(n: int) -> str:
    """The thesis engine on ``n`` mounts: the four thesis mounts repeated (slightly apart), rates shared out."""
    v6 = engsim.read_input(engsim.example_path("v6-diesel"))
    ref = engsim.example_path("v6-diesel").read_text()
    inertia = ref[ref.index("*************\nEngine mass"):ref.index("*************\nMount viscous")]
    m = [v6.mounts[i % 4] for i in range(n)]
    out = ["Engine weight. (Newtons)", "2711.66", "Engine C.G. coordinates. (Meters) (X Y Z)", "1.5366 0.0693 0.6610",
           "Engine mount coordinates. (Meters) (X Y Z mount 1, X Y Z mount 2 etc.)", str(n)]
    out += [" ".join(repr(x + 1e-5 * (i // 4)) for x in mt.position) for i, mt in enumerate(m)]
    out += ["Mount Stiffness."] + [" ".join(repr(k * 4 / n) for k in mt.rates) + " " +
                                   " ".join(repr(a) for a in mt.angles_deg) for mt in m]
    out += [inertia.rstrip("\n"), "Mount viscous damping. (N-sec/M)"] + ["45. 100. 150."] * n
    out += ["Mount structural damping. (N/M)"] + ["26000. 25000. 27000."] * n
    out += ["Number of cradle mounts. (enter 0 for no cradle)", "0", ""]
    return "\n".join(out)


def test_twenty_thousand_mounts_read_in_linear_time(tmp_path):
    """The reader's cost is linear in the mounts (the issue: 20,000 mounts took 94 s)."""
    times = {}
    for n in (2_000, 20_000):
        p = tmp_path / f"m{n}.2"
        p.write_text(_many_mounts_legacy(n))
        best = []
        for _ in range(3):  # the best of three: a run that another process (a parallel test worker) slowed
            t0 = time.perf_counter()
            s = read_input(p)
            best.append(time.perf_counter() - t0)
        times[n] = min(best)
        assert s.n_mounts == n and s.mounts[-1].name == f"mount{n}"
    # linear: 10x the mounts, about 10x the time (13x measured idle, the garbage collector's share growing
    # with the objects held); quadratic would be 100x: 30x parts the two with room for a loaded machine
    assert times[20_000] < 30 * times[2_000] + 0.5, times
    assert times[20_000] < 10.0, times


if __name__ == "__main__":  # pragma: no cover - see benchmarks/bench_fuzz.py
    import tempfile
    with tempfile.TemporaryDirectory() as d:
        print(run_fuzz(int(sys.argv[1]) if len(sys.argv) > 1 else 200, d).summary())
