"""FMPy imported without its run of ``/sbin/ldconfig -p``.

FMPy's ``__init__`` finds the C library with ``ctypes.util.find_library("c")`` (for calloc / free),
which on Linux starts ``/sbin/ldconfig -p`` and parses its list of every shared library: ~3 ms of
each command's start, for an answer that changes only with the linker cache
(``/etc/ld.so.cache``, what ``ldconfig -p`` prints). The answer is kept by that file's size and
modification time (:func:`common.statmemo.by_stat`) and handed to FMPy's import; without the
linker cache (not Linux, a static system) the lookup runs as before.
"""
from __future__ import annotations

import ctypes.util
import sys
from pathlib import Path

from common.statmemo import by_stat

#: the linker cache that ``ldconfig -p`` lists
LD_CACHE = Path("/etc/ld.so.cache")


def libc_name() -> str | None:
    """``ctypes.util.find_library("c")`` (``"libc.so.6"`` with glibc), kept while the linker
    cache is unchanged; None when there is no C library to find."""
    if not sys.platform.startswith("linux") or not LD_CACHE.exists():
        return ctypes.util.find_library("c")
    name = by_stat("libc", f"{sys.platform};{sys.implementation.cache_tag}", [LD_CACHE],
                   lambda: ctypes.util.find_library("c") or "")
    return name or None


def import_fmpy():
    """The ``fmpy`` module, its C library found by :func:`libc_name`."""
    if "fmpy" in sys.modules:
        return sys.modules["fmpy"]
    real = ctypes.util.find_library
    libc = libc_name()

    def find_library(name: str) -> str | None:
        return libc if name == "c" else real(name)

    ctypes.util.find_library = find_library  # what fmpy/__init__.py imports from ctypes.util
    try:
        import fmpy
    finally:
        ctypes.util.find_library = real
    return fmpy
