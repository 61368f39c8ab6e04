"""Malloc tuning of a command's own process (``engsim batch``): a library call leaves malloc as it is."""

from __future__ import annotations

__all__ = ["keep_freed_memory"]


def keep_freed_memory():
    """glibc's malloc: keep freed blocks up to 64 MiB for reuse instead of handing them back to the system.

    A 100,000-case study works through ~300 MB of numpy temporaries in 16,384-case chunks; given back,
    each chunk's come back as fresh pages (measured: 130,000 page faults, 0.3 s of system time; kept,
    half of them, and 0.04 to 0.08 s less for the whole run).  The process keeps at most 256 MiB it
    does not use.  Linux (glibc) only; elsewhere nothing changes.
    """
    import ctypes
    try:
        mallopt = ctypes.CDLL("libc.so.6").mallopt
    except (OSError, AttributeError):
        return
    m_trim_threshold, m_mmap_threshold = -1, -3  # <malloc.h>
    mallopt(m_mmap_threshold, 64 << 20)
    mallopt(m_trim_threshold, 256 << 20)
