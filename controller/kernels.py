"""The controller's compiled core (``controller/c/controller_core.[ch]``) through cffi.

The header is the one declaration of the structs and functions (:func:`common.native.load` hands
it to cffi); the RLS (eq. 16-17), the Diophantine solve (eq. 19-20) and the adaptive step run only
there. :func:`load` builds the library on first use (cached, prebuilt at install) and raises
:class:`common.ccache.CBuildError` when neither a prebuilt copy nor a C compiler is available:
there is no Python fallback on the run path (the numpy oracles of :mod:`controller.reference`
serve the tests).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from common import native

FOLDER = Path(__file__).resolve().parent / "c"
HEADER = FOLDER / "controller_core.h"
SOURCES = (FOLDER / "controller_core.c",)


def load():
    """``(ffi, lib)`` of the controller core (the same pair on every call in a process).

    Raises
    ------
    common.ccache.CBuildError
        No prebuilt library fits and no C compiler can build one (the message says what to install).
    """
    return native.load("controller_core", HEADER, SOURCES, what="the controller kernels")


def doubles(ffi, cdata_array, count: int) -> np.ndarray:
    """A writable float64 numpy view of the first ``count`` entries of a ``double[]`` struct field
    (the caller keeps the struct alive as long as the view)."""
    return np.frombuffer(ffi.buffer(cdata_array, 8 * count), dtype=np.float64)


def array_arg(ffi, values) -> object:
    """``values`` (a float64 C-contiguous array, or anything ``np.ascontiguousarray`` takes) as a
    ``double[]`` argument sharing the array's memory."""
    a = values if (isinstance(values, np.ndarray) and values.dtype == np.float64
                   and values.flags.c_contiguous) else np.ascontiguousarray(values, dtype=np.float64)
    return ffi.from_buffer("double[]", a)
