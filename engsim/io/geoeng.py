"""ENGSIM's geometry file (thesis Appendix A, ``GEOENG``): wireframe of the engine.

Layout (free format, numbers separated by any whitespace, rows may wrap)::

    N                     number of points
    x y z   (N rows)      point coordinates from the C.G., m, reference axes
    M                     number of pen moves
    p1 p2 ... pM          signed point numbers (1-based): positive draws a line
                          from the pen to that point, negative moves the pen
                          there without drawing

A positive entry while the pen has no position yet only places the pen.

The file goes through the checks of every input (:mod:`engsim.io.validate`):
a regular file within the size limit, ending with a line break, lines split
on ``\n`` only; numbers are Fortran's (``.21``, ``1.5D3``), finite and within
:data:`~engsim.io.limits.LENGTH_MAX`; counts are whole numbers up to
:data:`~engsim.io.limits.MAX_GEOMETRY_ITEMS`.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from engsim.errors import InputError
from engsim.io.validate import Where, check_values, clip, parse_count, read_input_text, split_lines

__all__ = ["Geometry", "read_geoeng", "parse_geoeng", "box_geometry"]


@dataclass(frozen=True)
class Geometry:
    """A wireframe: ``points`` (N, 3) m from the C.G.; ``segments`` (K, 2) 0-based index pairs."""

    points: np.ndarray
    segments: np.ndarray

    @property
    def extent(self) -> float:
        """Largest distance between two points, m (the engine's size)."""
        p = self.points
        return float(np.max(np.linalg.norm(p[:, None] - p[None], axis=-1))) if len(p) else 0.0


_NUMBER = re.compile(r"^[+-]?(?:\d+\.?\d*|\.\d+)(?:[eEdD][+-]?\d+)?$")
_INTEGER = re.compile(r"^[+-]?\d+\.?$")


def parse_geoeng(text: str, *, path: str = "<geometry>") -> Geometry:
    toks = [(t, no) for no, line in enumerate(split_lines(text), 1) for t in line.split()]
    pos = 0

    def take(what, integer=False):
        nonlocal pos
        if pos >= len(toks):
            last = toks[-1][1] if toks else None
            raise InputError(f"file ends before {what}", path=path, line=last, field=what,
                             hint="check the point and pen-move counts")
        text_, line = toks[pos]
        pos += 1
        if not (_INTEGER if integer else _NUMBER).match(text_):
            raise InputError(f"{clip(text_)} is not {'an integer' if integer else 'a number'}", path=path, line=line,
                             field=what, hint="write a number such as .2934 or an integer point number")
        if integer:
            return int(text_.rstrip(".")) if len(text_) < 12 else 10 ** 12, line
        val = float(text_.replace("D", "E").replace("d", "e"))
        check_values([val], "length", lambda k: (Where(path, line, what), text_))
        return val, line

    def count(what):
        text_, line = toks[pos] if pos < len(toks) else ("", None)
        take(what, integer=True)
        return parse_count(text_, what, "MAX_GEOMETRY_ITEMS", Where(path, line, what))

    n = count("number of points")
    pts = np.array([[take(f"point {i + 1} {'XYZ'[j]}")[0] for j in range(3)] for i in range(n)]).reshape(n, 3)
    m = count("number of pen moves")
    segs, pen = [], None
    for k in range(m):
        p, line = take(f"pen move {k + 1}", integer=True)
        if p == 0 or abs(p) > n:
            raise InputError(f"point number {p} is outside 1..{n}", path=path, line=line,
                             field=f"pen move {k + 1}", hint="use a signed point number from the list above")
        idx = abs(p) - 1
        if p > 0 and pen is not None and pen != idx:
            segs.append((pen, idx))
        pen = idx
    if pos != len(toks):
        raise InputError("extra numbers after the pen moves", path=path, line=toks[pos][1],
                         field="pen moves", hint=f"the count says {m}; fix it or remove the extras")
    return Geometry(points=pts, segments=np.array(segs, dtype=int).reshape(-1, 2))


def read_geoeng(path) -> Geometry:
    return parse_geoeng(read_input_text(path, utf8=False, what="geometry file"), path=str(path))


def box_geometry(half_extents) -> Geometry:
    """A box wireframe centred on the C.G. (used when no geometry file is given)."""
    h = np.asarray(half_extents, float)
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * h
    edges = [(i, j) for i in range(8) for j in range(i + 1, 8) if bin(i ^ j).count("1") == 1]
    return Geometry(points=corners, segments=np.array(edges))
