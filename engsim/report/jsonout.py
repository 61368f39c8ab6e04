"""The one JSON writer of the command line's ``--json`` outputs: strict RFC 8259, never ``NaN`` or ``Infinity``.

Python's ``json`` writes the non-standard constants ``NaN``, ``Infinity`` and ``-Infinity`` unless told not
to, and strict parsers in users' pipelines then reject the whole document.  :func:`to_json` writes a value
that does not exist as ``null``; inside an object it adds ``"<key>_null_reason"`` beside it, saying what the
number was (``"not a number"``, ``"+infinite"``, ``"-infinite"``), so a reader can tell a missing value from
a zero.  The walk converts numpy scalars and arrays too.
"""

from __future__ import annotations

import json
import math

__all__ = ["to_json", "strict", "NULL_REASON_SUFFIX"]

#: Suffix of the key that stands beside a ``null`` written for a non-finite number.
NULL_REASON_SUFFIX = "_null_reason"


def _reason(x: float) -> str:
    return "not a number" if math.isnan(x) else ("+infinite" if x > 0 else "-infinite")


def _number(v):
    """``v`` as a plain Python value when it is a number (numpy scalars included), else ``v``."""
    if isinstance(v, bool) or v is None or isinstance(v, (str, int)):
        return v
    if isinstance(v, float):
        return v
    item = getattr(v, "item", None)  # numpy scalar or 0-d array
    if item is not None and getattr(v, "ndim", 1) == 0:
        return item()
    tolist = getattr(v, "tolist", None)  # numpy array
    if tolist is not None:
        return tolist()
    return v


def strict(value):
    """A copy of ``value`` (dicts, lists, tuples, numbers, numpy values) with every non-finite float replaced
    by None, and ``<key>_null_reason`` added beside each such entry of a dict."""
    value = _number(value)
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        out = {}
        for k, v in value.items():
            v = _number(v)
            if isinstance(v, float) and not math.isfinite(v):
                out[k] = None
                out[f"{k}{NULL_REASON_SUFFIX}"] = _reason(v)
            else:
                out[k] = strict(v)
        return out
    if isinstance(value, (list, tuple)):
        return [strict(v) for v in value]
    return value


def to_json(doc, *, indent: int = 1) -> str:
    """``doc`` as strict JSON text with a final newline (see the module docstring)."""
    return json.dumps(strict(doc), indent=indent, allow_nan=False) + "\n"
