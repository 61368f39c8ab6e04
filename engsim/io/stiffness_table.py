"""Measured dynamic stiffness tables (issues 12 and 28): one mount axis's complex stiffness against frequency.

The file (pinned): CSV, SI whatever the input file's units (the column names say them), in one of two
forms; the header decides which.  A supplier's data sheet (``|k*|`` and the loss angle)::

    # optional comment lines start with '#'; blank lines are skipped
    frequency_hz,stiffness_n_per_m,loss_angle_deg
    1.0,210000.0,4.5
    5.0,236000.0,21.0
    ...

or an FE deck's frequency-dependent bushing (storage stiffness and viscous damping)::

    frequency_hz,storage_n_per_m,damping_n_s_per_m
    1.0,209000.0,2600.0
    5.0,220000.0,2700.0
    ...

- ``frequency_hz``: strictly increasing, >= 0;
- ``stiffness_n_per_m``: the dynamic stiffness MAGNITUDE ``|k*(f)|`` (what supplier data sheets
  plot), >= 0;
- ``loss_angle_deg``: the loss angle ``delta(f)``, 0..90 degrees;
- ``storage_n_per_m``: the storage stiffness ``K(f)``, >= 0; ``damping_n_s_per_m``: the damping ``B(f)``,
  >= 0; ``k*(f) = K(f) + i 2 pi f B(f)``;
- at least two rows; every value a finite number.

Interpolation (pinned, :class:`~engsim.model.system.StiffnessTable`): linear in frequency for the two
value columns (the stiffness and the loss angle, or the storage stiffness and the damping), constant
beyond the ends.  A bad table is one
:class:`~engsim.errors.InputError` naming the file, its line, the row (1 = the first data row)
and the column.  The file checks (regular file, size, UTF-8, final line break) are those of
:func:`engsim.io.validate.read_input_text`.
"""

from __future__ import annotations

import math

import numpy as np

from engsim.errors import InputError, ModelError
from engsim.io.atomic import write_text_atomic
from engsim.io.validate import Where, check_values, clip, read_input_text, split_lines
from engsim.model.system import StiffnessTable

__all__ = ["read_stiffness_table", "parse_stiffness_table", "format_stiffness_table", "write_stiffness_table",
           "COLUMNS", "STORAGE_COLUMNS"]

#: The header (pinned), in order: the magnitude/loss-angle form.
COLUMNS = ("frequency_hz", "stiffness_n_per_m", "loss_angle_deg")
#: The header of the storage/damping form (pinned), in order.
STORAGE_COLUMNS = ("frequency_hz", "storage_n_per_m", "damping_n_s_per_m")
_HEADERS = f"{','.join(COLUMNS)} or {','.join(STORAGE_COLUMNS)}"


def parse_stiffness_table(text: str, *, path: str = "<table.csv>") -> StiffnessTable:
    """A :class:`StiffnessTable` from CSV text (see the module docstring)."""
    path = str(path)
    header_line, rows, columns = None, [], COLUMNS
    for no, line in enumerate(split_lines(text), start=1):
        s = line.strip()
        if not s or s.startswith("#"):
            continue
        cells = [c.strip() for c in s.split(",")]
        if header_line is None:
            columns = tuple(c.lower() for c in cells)
            if columns not in (COLUMNS, STORAGE_COLUMNS):
                raise InputError(f"the header is {clip(s)}", path=path, line=no, field="header",
                                 hint=f"the first line (after # comments) must be {_HEADERS}")
            header_line = no
            continue
        if len(cells) != 3:
            raise InputError(f"row {len(rows) + 1} has {len(cells)} values, not 3", path=path, line=no,
                             field=f"row {len(rows) + 1}", hint=f"give {','.join(columns)} on every row")
        vals = []
        for col, cell in zip(columns, cells):
            w = Where(path, no, f"row {len(rows) + 1}, column {col}")
            try:
                x = float(cell)
            except ValueError:
                raise w.error(f"{clip(cell)} is not a number", "write a number such as 12.5 or 2.1e5") from None
            check_values([x], "value", lambda k, w=w, cell=cell: (w, cell))  # finite, within double precision
            vals.append(x)
        rows.append((no, vals))
    if header_line is None:
        raise InputError("no header and no rows", path=path, field="header",
                         hint=f"the first line must be {_HEADERS}, then one row per frequency")
    if len(rows) < 2:
        raise InputError(f"a table needs at least 2 rows, got {len(rows)}", path=path,
                         line=rows[0][0] if rows else header_line, field=f"row {len(rows) + 1}",
                         hint=f"give {columns[1]} and {columns[2]} at two or more frequencies")
    arr = np.array([v for _, v in rows], dtype=float)
    lines = [no for no, _ in rows]

    def where(r, c):
        return Where(path, lines[r], f"row {r + 1}, column {columns[c]}")

    f, k, d = arr.T
    if f[0] < 0:
        raise where(0, 0).error(f"negative frequency {f[0]:g} Hz", "frequencies are >= 0 Hz")
    bad = np.flatnonzero(np.diff(f) <= 0)
    if bad.size:
        r = int(bad[0]) + 1
        raise where(r, 0).error(f"frequencies are not strictly increasing ({f[r - 1]:g} then {f[r]:g} Hz)",
                                "list the rows from the lowest frequency up, each frequency once")
    storage = columns == STORAGE_COLUMNS
    bad = np.flatnonzero(k < 0)
    if bad.size:
        r = int(bad[0])
        if storage:
            raise where(r, 1).error(f"negative storage stiffness {k[r]:g} N/m", "the storage stiffness is >= 0 N/m")
        raise where(r, 1).error(f"negative stiffness {k[r]:g} N/m", "the dynamic stiffness magnitude is >= 0 N/m")
    bad = np.flatnonzero(d < 0) if storage else np.flatnonzero((d < 0) | (d > 90))
    if bad.size:
        r = int(bad[0])
        if storage:
            raise where(r, 2).error(f"negative damping {d[r]:g} N*s/m", "a passive mount's damping is >= 0 N*s/m")
        raise where(r, 2).error(f"loss angle {d[r]:g} degrees is outside 0..90",
                                "a passive mount's loss angle lies between 0 and 90 degrees")
    try:
        return StiffnessTable(frequency_hz=f, **{columns[1]: k, columns[2]: d}, source=path)
    except ModelError as exc:  # pragma: no cover - every rule is checked above with its row
        raise InputError(exc.message, path=path, field=exc.field, hint=exc.hint) from None


def read_stiffness_table(path) -> StiffnessTable:
    """Read a dynamic stiffness table (CSV, module docstring)."""
    return parse_stiffness_table(read_input_text(path, utf8=True, what="stiffness table"), path=str(path))


def format_stiffness_table(table: StiffnessTable, comment: str = "") -> str:
    """CSV text of ``table`` in its own form (shortest round-trip representation of each double: reads back
    exactly)."""
    out = [f"# {line}" for line in comment.splitlines()] + [",".join(table.columns)]
    for row in zip(*(getattr(table, c) for c in table.columns)):
        assert all(math.isfinite(v) for v in row)
        out.append(",".join(repr(float(v)) for v in row))
    return "\n".join(out) + "\n"


def write_stiffness_table(table: StiffnessTable, path, comment: str = "") -> None:
    """Write ``table`` as CSV, atomically."""
    write_text_atomic(path, format_stiffness_table(table, comment))
