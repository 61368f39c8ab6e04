"""One BLAS thread for the MuJoCo side's small linear algebra (private).

``engsim verify``'s fits, ERA and modal projections work on matrices of a few
hundred rows: OpenBLAS threads only add synchronization there, and when the
machine's other core is busy a threaded call waits for it (the ERA's 240 x 126
SVD measured 0.01 s with one thread and up to 1 s with two on the 2-core
development machine under load).  The same mechanism as
:func:`engsim.studies.optimize.limited_blas_threads` (OpenBLAS's own
``openblas_set_num_threads``, found in the loaded libraries), kept here so that
the MuJoCo side does not import the studies; the two could share one module.
"""

from __future__ import annotations

import contextlib

__all__ = ["one_blas_thread"]

#: (get, set) symbol names of the thread count in the OpenBLAS builds numpy and scipy ship
#: (scipy-openblas: ``scipy_openblas_*``, ``*64_`` with 64-bit integers) and of a plain OpenBLAS.
_SYMBOLS = tuple((f"{pre}openblas_get_num_threads{suf}", f"{pre}openblas_set_num_threads{suf}")
                 for pre in ("scipy_", "") for suf in ("", "64_"))
_cache: dict = {}


def _controls() -> list:
    """(get, set) ctypes functions of every OpenBLAS loaded in this process (Linux; else none)."""
    import ctypes
    try:
        with open("/proc/self/maps", encoding="utf-8", errors="replace") as f:
            paths = sorted({ln.split(None, 5)[5].strip() for ln in f
                            if len(ln.split(None, 5)) == 6 and "openblas" in ln.rsplit("/", 1)[-1].lower()})
    except OSError:
        return []
    out = []
    for path in paths:
        if path not in _cache:
            found = []
            try:
                lib = ctypes.CDLL(path)
            except OSError:
                lib = None
            for get, set_ in _SYMBOLS if lib is not None else ():
                if hasattr(lib, get) and hasattr(lib, set_):
                    g, s = getattr(lib, get), getattr(lib, set_)
                    g.restype, g.argtypes = ctypes.c_int, []
                    s.restype, s.argtypes = None, [ctypes.c_int]
                    found.append((g, s))
                    break
            _cache[path] = found
        out += _cache[path]
    return out


@contextlib.contextmanager
def one_blas_thread():
    """Run the block with one thread in every loaded OpenBLAS, then restore each count
    (process-wide while it runs; a no-op where the libraries cannot be found)."""
    changed = []
    try:
        for get, set_ in _controls():
            k = int(get())
            if k > 1:
                set_(1)
                changed.append((set_, k))
        yield
    finally:
        for set_, k in reversed(changed):
            set_(k)
