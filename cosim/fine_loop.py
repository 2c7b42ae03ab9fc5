"""The master's fine loop compiled (``cosim/c/fine_loop.c``), for FMU plants.

A controller period is 100 plant steps with the analog loop between them; in Python each costs
~4 us of interpreter and ctypes overhead on top of the FMU's own ~4 us. The C loop calls the
FMU's exported FMI functions directly (and, for Model Exchange FMUs, the compiled integrator of
:mod:`fmu.me`) and does the same arithmetic in the same order, so its results are bit-identical to
the Python loop (tested). It is compiled at install (pneumo_cli/prebuild.py) or on first use and
cached; without a compiler, or for
in-process plants and bindings other than one scalar Float64 input, the master uses the Python loop.
"""
from __future__ import annotations

import ctypes
import os
from ctypes import POINTER, byref, c_double, c_int, c_size_t, c_uint, c_void_p
from pathlib import Path

SOURCE = Path(__file__).with_name("c") / "fine_loop.c"
_LIB = None


def load_library():
    """Compile (once, cached by source hash) and load the kernel; ``None`` if no compiler."""
    global _LIB
    if _LIB is not None:
        return _LIB
    from common.ccache import CBuildError, build_library

    try:
        so = build_library("fine_loop", [SOURCE], ("-O2", "-fPIC", "-shared", "-ffp-contract=off"),
                           what="the master's fine loop")
    except CBuildError:
        return None
    lib = ctypes.CDLL(str(so))
    f = lib.pneumo_fine_loop
    f.argtypes = [c_int, c_void_p, c_void_p, c_void_p, c_void_p, c_void_p, c_int, POINTER(c_uint),
                  POINTER(c_uint), c_size_t, POINTER(c_double), POINTER(c_double), c_double, c_int, c_int,
                  c_double, c_double, c_double, c_int, c_size_t, POINTER(c_uint), POINTER(c_double),
                  POINTER(c_double), POINTER(c_int), POINTER(c_int)]
    f.restype = c_int
    _LIB = lib
    return lib


class NativeBlock:
    """``run(n, h, analog, cmd, kp, vsat, i_dp, extra) -> y`` advancing a bound FMU by ``n`` steps.

    ``extra``: ``None`` or an ``(n, m)`` C-contiguous float array of the values of the inputs bound
    with :meth:`bind_extra` at the start of each step (time tables).
    """

    WHERE = {1: "set input", 2: "step", 3: "get output", 4: "non-finite output", 5: "terminate request"}

    def __init__(self, io, lib):
        (self.major, setf, stepf, getf, inst, ctx, style, self.u_vr, self.y_vr, self.y_buf) = io.native()
        self.io = io
        self.ny = len(io.output_names)
        addr = lambda fn: fn if isinstance(fn, int) else ctypes.cast(fn, c_void_p).value  # noqa: E731
        self.set, self.step, self.get = addr(setf), addr(stepf), addr(getf)
        self.inst = inst.value
        self.me = 1 if style == "me" else 0
        self.ctx = ctx
        self.fn = lib.pneumo_fine_loop
        self.n_extra = 0
        self.extra_vr = (c_uint * 1)()
        self.t = c_double(io.plant.time)
        self.v = c_double(0.0)
        self.k = c_int(0)
        self.where = c_int(0)
        import numpy as np

        self.y = np.ctypeslib.as_array(self.y_buf)[: self.ny]

    def bind_extra(self, vrs) -> None:
        """Value references of further scalar Float64 inputs set at every step from ``extra``."""
        self.n_extra = len(vrs)
        self.extra_vr = (c_uint * max(len(vrs), 1))(*vrs)

    def run(self, n, h, analog, cmd, kp, vsat, i_dp, extra=None):
        ex = extra.ctypes.data_as(POINTER(c_double)) if extra is not None and self.n_extra else None
        st = self.fn(self.major, self.set, self.step, self.get, self.inst, self.ctx, self.me, self.u_vr,
                     self.y_vr, self.ny, self.y_buf, byref(self.t), h, n, analog, cmd, kp, vsat, i_dp,
                     self.n_extra if ex is not None else 0, self.extra_vr, ex, byref(self.v),
                     byref(self.k), byref(self.where))
        self.io.advance_time(self.t.value)
        if st != 0:
            p = self.io.plant
            if hasattr(p, "note_status") and not self.me:
                p.note_status(st)  # error/fatal: close() then makes only the calls FMI allows
            what = self.WHERE.get(self.where.value, "call") if not (self.where.value == 2 and not self.me) \
                else "doStep"
            if self.where.value == 5:
                raise RuntimeError(p._call_error("fmi3DoStep", "the FMU requested termination (terminateSimulation)"))
            if self.me and self.where.value == 2 and getattr(p, "_me", None) is not None:
                raise RuntimeError(p._call_error("Model Exchange integration", p._me.message or f"status {st}"))
            detail = f"FMU {what} failed at t = {self.t.value:.6g} s (status {st}) after {self.k.value} of {n} fine steps"
            err = p.log.last_error if hasattr(p, "log") else None
            raise RuntimeError(detail + (f"; FMU log: {err}" if err else ""))
        return self.y

    @property
    def last_v(self) -> float:
        return self.v.value


def native_block(io):
    """A :class:`NativeBlock` for ``io`` when possible, else ``None`` (use the Python loop)."""
    if os.environ.get("PNEUMO_PY_LOOP") or not hasattr(io, "native") or io.native() is None:
        return None
    if len(io.input_names) != 1:
        return None
    lib = load_library()
    return NativeBlock(io, lib) if lib is not None else None
