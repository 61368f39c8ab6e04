"""OpenBLAS thread count for small linear algebra (private; shared by verify and optimize).

``engsim verify``'s fits and ERA and ``engsim optimize``'s SLSQP work on
matrices of a few dozen to a few hundred rows: OpenBLAS threads only add
synchronization there, and when the machine's other core is busy a threaded
call waits for it (measured on the 2-core development machine under load: the
ERA's 240 x 126 SVD 0.01 s with one thread and up to 1 s with two; SLSQP's
iteration 7 to 37 times slower with two).  The count is set through
OpenBLAS's own ``openblas_set_num_threads``, found in the loaded libraries;
a no-op where they cannot be found (not Linux, another BLAS).
"""

from __future__ import annotations

import contextlib

__all__ = ["openblas_controls", "limited_blas_threads", "one_blas_thread"]

#: (get, set) symbol names of the thread count in the OpenBLAS builds numpy and scipy ship
#: (scipy-openblas: ``scipy_openblas_*`` with 32-bit integers, ``*64_`` with 64-bit) and of a plain OpenBLAS.
_SYMBOLS = tuple((f"{pre}openblas_get_num_threads{suf}", f"{pre}openblas_set_num_threads{suf}")
                 for pre in ("scipy_", "") for suf in ("", "64_"))
_cache: dict = {}


def openblas_controls() -> list:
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
def limited_blas_threads(n: int = 1):
    """Run the block with at most ``n`` threads in every loaded OpenBLAS, then restore each count
    (process-wide while the block runs)."""
    changed = []
    try:
        for get, set_ in openblas_controls():
            k = int(get())
            if k > n:
                set_(int(n))
                changed.append((set_, k))
        yield
    finally:
        for set_, k in reversed(changed):
            set_(k)


def one_blas_thread():
    """``limited_blas_threads(1)``."""
    return limited_blas_threads(1)
