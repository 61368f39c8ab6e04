"""Many floats as text, fast: the rows of a float array as comma-separated decimals.

A 100,000-case study writes about two million floats into ``results.jsonl`` and
``summary.csv``; Python's ``repr`` of a float costs about 0.5 us, which alone
is as long as computing the frequencies.  With the optional ``orjson`` package
(``pip install engsim[speed]``) the whole array is formatted in one call (its
float printer is Ryu: shortest round-trip digits, like ``repr``) at about a
tenth of that.  Without it the same values are written through ``repr``.
Either way every number reads back to the identical double; only the text of
some numbers differs (``1e-05`` against ``0.00001``), which JSON and CSV
readers do not see.
"""

from __future__ import annotations

import numpy as np

try:  # optional accelerator
    import orjson as _orjson
except ImportError:  # pragma: no cover - exercised by the fallback test through `_rows_repr`
    _orjson = None

__all__ = ["float_rows", "float_text"]


def _rows_repr(a: np.ndarray) -> list:
    return [str(r)[1:-1].replace(" ", "") for r in a.tolist()]  # repr of each float, comma-separated


def _rows_orjson(a: np.ndarray) -> list:
    text = _orjson.dumps(a, option=_orjson.OPT_SERIALIZE_NUMPY).decode()
    return text[2:-2].split("],[")


def float_rows(a) -> list:
    """``["1.5,2.0,...", ...]``: each row of the 2-D float array ``a`` as text.

    The values must be finite (callers format only the successful cases:
    a NaN would become ``null`` with orjson and ``nan`` without).
    """
    a = np.ascontiguousarray(a, dtype=np.float64)
    if a.ndim != 2:
        raise ValueError(f"expected a 2-D array, got shape {a.shape}")
    if not a.shape[0]:
        return []
    if not a.shape[1]:
        return [""] * a.shape[0]
    if _orjson is None:
        return _rows_repr(a)
    return _rows_orjson(a)


def float_text(values) -> str:
    """``"1.5,2.0"``: a 1-D sequence of finite floats as :func:`float_rows` writes a row."""
    return float_rows(np.asarray(values, dtype=np.float64).reshape(1, -1))[0]
