"""The compiled per-sample kernels of ``controller/c/kernels.c`` (RLS update, Diophantine solve).

:func:`load` compiles them on first use (cached, :mod:`common.ccache`) and returns ``None`` when
no C compiler is available or ``PNEUMO_PY_CONTROLLER=1`` is set; the callers then use their
Python implementations, which stay the reference the kernels are tested against.
"""
from __future__ import annotations

import ctypes
import os
from ctypes import Structure, c_char_p, c_double, c_int, c_long, c_void_p
from pathlib import Path

SOURCE = Path(__file__).resolve().parent / "c" / "kernels.c"
_LIB = None
_TRIED = False


class RlsCtx(Structure):
    _fields_ = [("m", c_int), ("Z", c_void_p), ("g", c_void_p), ("lam", c_double), ("dead_zone", c_double),
                ("cov_max", c_double), ("reset_min", c_double), ("P0", c_double), ("e", c_double),
                ("n_updates", c_long), ("n_skipped", c_long), ("n_resets", c_long)]


class DiophCtx(Structure):
    _fields_ = [("n", c_int), ("M", c_void_p), ("ipiv", c_void_p), ("work", c_void_p), ("iwork", c_void_p),
                ("x", c_void_p), ("getrf", c_void_p), ("gecon", c_void_p), ("getrs", c_void_p),
                ("s", c_double), ("cond", c_double)]


PN_MAXN = 8


class AdaptCtx(Structure):
    _fields_ = [("rls", c_void_p), ("dio", c_void_p), ("n", c_int), ("phi", c_void_p), ("a_star", c_void_p),
                ("cond_max", c_double), ("u_limit", c_double), ("good", c_double * (2 * PN_MAXN)),
                ("l", c_double * PN_MAXN), ("p", c_double * PN_MAXN), ("nl", c_int), ("np", c_int),
                ("lead_l", c_double * PN_MAXN), ("lead_p", c_double * PN_MAXN), ("nl0", c_int), ("np0", c_int),
                ("eh", c_double * PN_MAXN), ("uh", c_double * PN_MAXN), ("H", c_int),
                ("n_updates", c_long), ("n_fallbacks", c_long), ("n_nonfinite", c_long), ("last_cond", c_double)]


def _capsule_pointer(capsule) -> int:
    get_name = ctypes.pythonapi.PyCapsule_GetName
    get_name.restype = c_char_p
    get_name.argtypes = [ctypes.py_object]
    get_ptr = ctypes.pythonapi.PyCapsule_GetPointer
    get_ptr.restype = c_void_p
    get_ptr.argtypes = [ctypes.py_object, c_char_p]
    return get_ptr(capsule, get_name(capsule))


_CYTHON_LAPACK = "scipy.linalg.cython_lapack"


def _cython_lapack():
    """scipy's ``cython_lapack`` module (the LAPACK scipy.linalg.lapack calls).

    Importing it the usual way imports the whole ``scipy.linalg`` package first (~0.2 s of every
    ``pneumo run``, issue 15), which the kernels do not need: while ``scipy.linalg`` is not imported
    yet the extension is loaded from its file and registered under its own name, so a later
    ``import scipy.linalg`` uses the same module. Any problem falls back to the usual import."""
    import sys

    mod = sys.modules.get(_CYTHON_LAPACK)
    if mod is not None:
        return mod
    if "scipy.linalg" not in sys.modules:
        try:
            import importlib.machinery
            import importlib.util

            spec = importlib.util.find_spec("scipy")
            folder = Path(spec.origin).parent / "linalg"
            for suffix in importlib.machinery.EXTENSION_SUFFIXES:
                f = folder / f"cython_lapack{suffix}"
                if f.is_file():
                    loader = importlib.machinery.ExtensionFileLoader(_CYTHON_LAPACK, str(f))
                    mod = importlib.util.module_from_spec(importlib.util.spec_from_loader(_CYTHON_LAPACK, loader))
                    loader.exec_module(mod)
                    sys.modules[_CYTHON_LAPACK] = mod
                    return mod
        except Exception:  # noqa: BLE001 - any layout surprise: the usual import below
            sys.modules.pop(_CYTHON_LAPACK, None)
    from scipy.linalg import cython_lapack

    return cython_lapack


def lapack_pointers() -> tuple[int, int, int]:
    """Addresses of dgetrf, dgecon, dgetrs: the LAPACK that scipy.linalg.lapack calls."""
    cap = _cython_lapack().__pyx_capi__
    return tuple(_capsule_pointer(cap[n]) for n in ("dgetrf", "dgecon", "dgetrs"))


def load():
    """The loaded kernel library, or ``None`` (Python fallback)."""
    global _LIB, _TRIED
    if os.environ.get("PNEUMO_PY_CONTROLLER"):
        return None
    if _TRIED:
        return _LIB
    _TRIED = True
    from common.ccache import CBuildError, build_library

    try:
        so = build_library("controller_kernels", [SOURCE], ("-O2", "-fPIC", "-shared", "-ffp-contract=off"),
                           what="the controller kernels")
    except CBuildError:
        return None
    lib = ctypes.CDLL(str(so))
    lib.pneumo_rls_update.argtypes = [c_void_p, c_void_p, c_double]
    lib.pneumo_rls_update.restype = c_int
    lib.pneumo_dioph_solve.argtypes = [c_void_p, c_void_p, c_void_p, c_double]
    lib.pneumo_dioph_solve.restype = c_int
    lib.pneumo_adaptive_step.argtypes = [c_void_p, c_double, c_double, c_int, c_int, c_void_p]
    lib.pneumo_adaptive_step.restype = c_int
    _LIB = lib
    return lib
