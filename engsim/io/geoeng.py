"""ENGSIM's geometry file (thesis Appendix A, ``GEOENG``): wireframe of the engine.

Layout (free format, numbers separated by any whitespace, rows may wrap)::

    N                     number of points
    x y z   (N rows)      point coordinates from the C.G., m, reference axes
    M                     number of pen moves
    p1 p2 ... pM          signed point numbers (1-based): positive draws a line
                          from the pen to that point, negative moves the pen
                          there without drawing

A positive entry while the pen has no position yet only places the pen.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from engsim.errors import InputError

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


def parse_geoeng(text: str, *, path: str = "<geometry>") -> Geometry:
    toks = [(t, no) for no, line in enumerate(text.splitlines(), 1) for t in line.split()]
    pos = 0

    def take(what, integer=False):
        nonlocal pos
        if pos >= len(toks):
            last = toks[-1][1] if toks else None
            raise InputError(f"file ends before {what}", path=path, line=last, field=what,
                             hint="check the point and pen-move counts")
        text_, line = toks[pos]
        pos += 1
        try:
            val = float(text_.replace("D", "E").replace("d", "e"))
        except ValueError:
            raise InputError(f"{text_!r} is not a number", path=path, line=line, field=what) from None
        if not np.isfinite(val) or (integer and val != int(val)):
            raise InputError(f"{text_!r} is not {'an integer' if integer else 'finite'}",
                             path=path, line=line, field=what)
        return (int(val) if integer else val), line

    n, _ = take("number of points", integer=True)
    pts = np.array([[take(f"point {i + 1} {'XYZ'[j]}")[0] for j in range(3)] for i in range(n)]).reshape(n, 3)
    m, _ = take("number of pen moves", integer=True)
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
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8", errors="replace")
    except OSError as exc:
        raise InputError(f"cannot read file ({exc.strerror})", path=str(path)) from None
    return parse_geoeng(text, path=str(path))


def box_geometry(half_extents) -> Geometry:
    """A box wireframe centred on the C.G. (used when no geometry file is given)."""
    h = np.asarray(half_extents, float)
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * h
    edges = [(i, j) for i in range(8) for j in range(i + 1, 8) if bin(i ^ j).count("1") == 1]
    return Geometry(points=corners, segments=np.array(edges))
