"""Compiled libraries behind a typed interface: cffi (ABI mode) reading the library's own header.

The C header is the one declaration of every struct and function a library exports: :func:`load`
hands its text to ``cffi.FFI.cdef`` (preprocessor lines other than ``#define NAME <int>`` are
dropped, so the header stays an ordinary C header), then opens the library built by
:func:`common.ccache.build_library` (prebuilt at install, cached otherwise). Python then calls the
functions with cffi's type checks: structs are ``ffi.new("Type *")``, arrays are passed with
``ffi.from_buffer("double[]", array)`` -- no hand-copied ``ctypes`` mirrors, no raw addresses.
"""
from __future__ import annotations

import re
from pathlib import Path

from common.ccache import build_library

#: the flags every project kernel is compiled with: no fused multiply-add, so that results do not
#: depend on which instructions a compiler picks
FLAGS = ("-O2", "-fPIC", "-shared", "-ffp-contract=off")

_KEEP = re.compile(r"^\s*#\s*define\s+\w+\s+-?\d+\s*$")
_LOADED: dict[tuple, tuple] = {}


def declarations(header: Path) -> str:
    """The header's text as cffi's ``cdef`` takes it: preprocessor lines other than integer
    ``#define`` constants removed, line continuations joined."""
    text = Path(header).read_text().replace("\\\n", " ")
    text = re.sub(r"/\*.*?\*/", " ", text, flags=re.S)
    return "\n".join(line for line in text.splitlines()
                     if not line.lstrip().startswith("#") or _KEEP.match(line))


def load(stem: str, header: Path, sources, what: str, flags=FLAGS, include_dirs=(), libs=("-lm",)):
    """``(ffi, lib)`` for the library ``stem`` built from ``sources`` and declared by ``header``.

    Parameters
    ----------
    stem : str
        File name prefix of the library (``controller_core``).
    header : path
        The header that declares what the library exports (read by ``cffi``).
    sources : sequence of path
        The ``.c`` files and headers the library is built from (all in the cache key).
    what : str
        The library's name in error messages ("the controller kernels").

    Returns
    -------
    tuple
        ``(cffi.FFI, library)``; the same pair on every call in a process.

    Raises
    ------
    common.ccache.CBuildError
        No prebuilt copy fits and no C compiler can build it (the message says what to install).
    """
    key = (stem, str(header), tuple(str(s) for s in sources), tuple(flags), tuple(map(str, include_dirs)),
           tuple(libs))
    if key not in _LOADED:
        import cffi

        so = build_library(stem, [*sources, header], flags, include_dirs, libs, what=what)
        ffi = cffi.FFI()
        ffi.cdef(declarations(header))
        _LOADED[key] = (ffi, ffi.dlopen(str(so)))
    return _LOADED[key]
